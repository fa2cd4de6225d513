"""From probe.json: for vehicles a, b, how each saw the other.  usage: pview.py OUT a b t0 t1 [step]"""
import json, sys, math, bisect
rows = json.load(open(sys.argv[1] + "/probe.json")); a, b = int(sys.argv[2]), int(sys.argv[3])
t0, t1 = float(sys.argv[4]), float(sys.argv[5]); step = float(sys.argv[6]) if len(sys.argv) > 6 else 1.0
by = {}
for r in rows:
    if r["preds"] is not None: by.setdefault(r["v"], []).append(r)
def at(v, t):
    ts = [r["t"] for r in by[v]]; i = min(bisect.bisect_left(ts, t), len(ts) - 1); return by[v][i]
t = t0
while t <= t1:
    ra, rb = at(a, t), at(b, t)
    d = math.hypot(ra["est"][0] - rb["est"][0], ra["est"][1] - rb["est"][1])
    out = f"{t:6.1f} est-d {d:5.1f} u {ra['est'][3]:.2f}/{rb['est'][3]:.2f} {ra['status']}/{rb['status']} {ra['relax'][11:]}/{rb['relax'][11:]}"
    for me, other, r in ((a, b, ra), (b, a, rb)):
        o = at(other, r["t"])["est"]
        ps = [p for p in (r["preds"] or []) if p[0] == other]
        s = []
        for p in ps:
            err = math.hypot(p[2][0] - o[0], p[2][1] - o[1]); dp = math.hypot(p[2][0] - r["est"][0], p[2][1] - r["est"][1])
            s.append(f"age {r['t'] - (p[1] if p[1] is not None else r['t']):4.1f} err {err:4.1f} pd {dp:4.1f}")
        out += f" | {me}>{other}: " + ("; ".join(s) if s else "none")
    print(out); t += step
