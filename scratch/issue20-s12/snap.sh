#!/bin/bash
# usage: snap.sh DIR  -- copy /work/main's tree for a bench
rm -rf $1 && mkdir $1 && cd /work/main && tar -c autonomy bridge vehicle_model config pyproject.toml | tar -x -C $1 && mkdir -p $1/tables && ln -sfn /work/main/tables/remus100 $1/tables/remus100 && cp tables/*.toml $1/tables/
