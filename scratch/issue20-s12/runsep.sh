#!/bin/bash
# usage: runsep.sh OUT seed:kind ...
out=$1; shift; mkdir -p $out
run() { s=${1%%:*}; k=${1##*:}; cd /work/main && .venv/bin/rasauv scenario generate --seed $s --kind $k --short --out $out/g$s.toml >/dev/null && .venv/bin/rasauv sim $out/g$s.toml --out $out/r$s --quiet > $out/r$s.txt 2>&1; }
n=0; for a in "$@"; do run $a & n=$((n+1)); [ $((n%2)) -eq 0 ] && wait; done; wait
