#!/bin/bash
# usage: probeall.sh CODE OUT seed:kind ...  -- generate + probe each (2 at a time)
code=$1; out=$2; shift 2; mkdir -p $out
run() { s=${1%%:*}; k=${1##*:}; cd $code && PYTHONPATH=$code /work/main/.venv/bin/python -m autonomy.cli scenario generate --seed $s --kind $k --short --out $out/g$s.toml >/dev/null && PYTHONPATH=$code /work/main/.venv/bin/python /tmp/h/probe.py $out/g$s.toml $out/r$s 0 100000 > $out/r$s.txt 2>&1; }
for a in "$@"; do run $a & while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 1; done; done; wait
