#!/usr/bin/env bash
# fig6.sh CODEDIR OUTDIR SEED... : paper-fig6 at each seed, two at a time; prints each seed's verdict
code=$1; out=$2; shift 2; mkdir -p $out
cd $code
for s in "$@"; do
  ( PYTHONPATH=$code /work/main/.venv/bin/python -m autonomy.cli sim config/scenarios/paper-fig6.toml --seed $s --out $out/s$s --quiet > $out/s$s.log 2>&1 ) &
  while [ $(jobs -r | wc -l) -ge 2 ]; do sleep 2; done
done
wait
for s in "$@"; do printf "seed %s: " $s; grep -E "collisions|min_separation_m|min_clearance_m|expect_ok|formation_error|modes " $out/s$s.log | tr -s ' ' | tr '\n' ';'; grep "expect:" $out/s$s.log | tr '\n' ';'; echo; done
