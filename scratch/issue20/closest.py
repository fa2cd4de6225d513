"""Closest approaches between vehicles from /estimate (or truth if present). usage: closest.py DIR [topic]"""
import json, sys, glob, os, math
from mcap.reader import make_reader
import numpy as np
d = sys.argv[1]; topic = sys.argv[2] if len(sys.argv) > 2 else "/estimate"
tr = {}
for p in sorted(glob.glob(f"{d}/vehicle-*.mcap")):
    v = int(os.path.basename(p)[8:-5])
    ts, xs = [], []
    with open(p, "rb") as f:
        for sch, ch, m in make_reader(f).iter_messages(topics=[topic]):
            msg = json.loads(m.data)
            if topic == "/estimate":
                ts.append(msg["t_s"]); xs.append((msg["x_m"], msg["y_m"]))
            else:
                ts.append(m.log_time / 1e9); xs.append((msg["pose"]["position"]["y"], msg["pose"]["position"]["x"]))
    tr[v] = (np.array(ts), np.array(xs))
grid = np.arange(0, max(t[0].max() for t in tr.values()), 0.5)
P = {v: np.column_stack([np.interp(grid, t, x[:, 0]), np.interp(grid, t, x[:, 1])]) for v, (t, x) in tr.items()}
vs = sorted(P)
for i in vs:
    for j in vs:
        if j <= i: continue
        dd = np.hypot(*(P[i] - P[j]).T)
        k = int(dd.argmin())
        print(f"{i}-{j}: min {dd[k]:.2f} m at {grid[k]:.1f} s  at {P[i][k].round(1)} / {P[j][k].round(1)}")
