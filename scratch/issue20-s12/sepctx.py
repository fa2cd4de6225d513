"""Closest pair in a run and what each was doing.  usage: sepctx.py DIR"""
import json, sys, glob, os
from mcap.reader import make_reader
import numpy as np
d = sys.argv[1]
tr, modes, dec = {}, {}, {}
for p in sorted(glob.glob(f"{d}/vehicle-*.mcap")):
    v = int(os.path.basename(p)[8:-5]); ts, xs, ms, ds = [], [], [], []
    with open(p, "rb") as f:
        for sch, ch, m in make_reader(f).iter_messages(topics=["/estimate", "/mode", "/decision"]):
            x = json.loads(m.data)
            if ch.topic == "/estimate": ts.append(x["t_s"]); xs.append((x["x_m"], x["y_m"], x["psi_rad"], x["u_mps"]))
            elif ch.topic == "/mode": ms.append((x["t_s"], x["mode"]))
            else: ds.append((x["t_s"], x["status"], x["relaxation"], round(x["rpm"])))
    tr[v] = (np.array(ts), np.array(xs)); modes[v] = ms; dec[v] = ds
grid = np.arange(0, min(t[0].max() for t in tr.values()), 0.5)
P = {v: np.column_stack([np.interp(grid, t, x[:, i]) for i in range(4)]) for v, (t, x) in tr.items()}
best = None
for i in P:
    for j in P:
        if j <= i: continue
        dd = np.hypot(P[i][:, 0] - P[j][:, 0], P[i][:, 1] - P[j][:, 1]); k = int(dd.argmin())
        if best is None or dd[k] < best[0]: best = (dd[k], i, j, k)
dmin, i, j, k = best; t = grid[k]
summ = json.load(open(f"{d}/summary.json"))
at = summ.get("min_separation_at")
if at:
    i, j = at["vehicles"]; t = at["t_s"]; k = int(np.searchsorted(grid, t)); k = min(k, len(grid) - 1)
    dmin = summ["min_separation_m"]
    est_d = float(np.hypot(P[i][k, 0] - P[j][k, 0], P[i][k, 1] - P[j][k, 1]))
    print(f"  truth {at['at_ne_m']}  estimates then {est_d:.2f} m apart")
def mode_at(v, t): return [m for (tt, m) in modes[v] if tt <= t][-1]
def decs(v, t): 
    return sorted(set((s, r) for (tt, s, r, _) in dec[v] if t - 10 <= tt <= t))
print(f"{d}: {i}-{j} {dmin:.2f} m at {t:.1f}s")
for v in (i, j):
    x = P[v][k]
    print(f"  v{v} {mode_at(v,t):9s} pos ({x[0]:.0f},{x[1]:.0f}) psi {x[2]:.2f} u {x[3]:.2f}  last10s: {decs(v,t)}")
others = {v: mode_at(v, t) for v in P if v not in (i, j)}
print("  others", others)
