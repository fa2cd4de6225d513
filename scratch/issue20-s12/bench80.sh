#!/bin/bash
# usage: bench80.sh DIR NAME  -- seeds 101-180 from DIR into /tmp/s12/NAME.json
cd $1 && PYTHONPATH=$1 /work/main/.venv/bin/python -m autonomy.cli bench robustness --short --seed0 101 --scenarios 80 --jobs 2 --json /tmp/s12/$2.json > /tmp/s12/$2.log 2>&1
