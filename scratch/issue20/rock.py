"""Each vehicle's worst clearance from the scenario's obstacles (from its /estimate) and when.
usage: rock.py SCENARIO DIR"""
import json, sys, glob, os
import numpy as np
from mcap.reader import make_reader
from autonomy.scenario import load_scenario
w = load_scenario(sys.argv[1]).world()
d = sys.argv[2]
for p in sorted(glob.glob(f"{d}/vehicle-*.mcap")):
    v = int(os.path.basename(p)[8:-5])
    t, xy = [], []
    with open(p, "rb") as f:
        for sch, ch, m in make_reader(f).iter_messages(topics=["/estimate"]):
            e = json.loads(m.data); t.append(e["t_s"]); xy.append((e["x_m"], e["y_m"]))
    sd = w.signed_distance_m(np.array(xy)).min(axis=1)
    i = int(np.argmin(sd))
    print(f"vehicle {v}: min {sd[i]:.2f} m at {t[i]:.1f} s at ({xy[i][0]:.1f}, {xy[i][1]:.1f})")
