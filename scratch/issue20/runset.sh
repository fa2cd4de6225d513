#!/bin/bash
# usage: runset.sh CODEDIR OUTDIR "seed kind" ...   (two at a time)
code=$1; out=$2; shift 2
mkdir -p $out
run() { set -- $1; cd $code && PYTHONPATH=$code /work/main/.venv/bin/python -m autonomy.cli scenario generate --seed $1 --kind $2 --short --out $out/g$1.toml >/dev/null && PYTHONPATH=$code /work/main/.venv/bin/python -m autonomy.cli sim $out/g$1.toml --out $out/r$1 --quiet > $out/r$1.txt 2>&1; }
n=0
for s in "$@"; do run "$s" & n=$((n+1)); if [ $((n%2)) -eq 0 ]; then wait; fi; done; wait
