#!/bin/bash
# usage: bench80j1.sh DIR NAME  -- seeds 101-180, one job, into /tmp/s12/NAME.json
cd $1 && PYTHONPATH=$1 /work/main/.venv/bin/python -m autonomy.cli bench robustness --short --seed0 101 --scenarios 80 --jobs 1 --json /tmp/s12/$2.json > /tmp/s12/$2.log 2>&1
