"""The closest approach of each run: each vehicle's bearing to the other (is it in its +-60 deg sweep?).
usage: blind.py DIR"""
import json, math, bisect, sys, glob, os, itertools
from mcap.reader import make_reader
d = sys.argv[1]
E = {}
for p in glob.glob(f"{d}/vehicle-*.mcap"):
    v = int(os.path.basename(p)[8:-5])
    rows = []
    with open(p, "rb") as f:
        for sch, ch, m in make_reader(f).iter_messages(topics=["/estimate"]):
            rows.append(json.loads(m.data))
    E[v] = rows
def at(v, t):
    ts = [r['t_s'] for r in E[v]]
    return E[v][min(bisect.bisect(ts, t), len(ts) - 1)]
best = None
for a, b in itertools.combinations(sorted(E), 2):
    tb = [r['t_s'] for r in E[b]]
    for r in E[a][::5]:
        o = E[b][min(bisect.bisect(tb, r['t_s']), len(tb) - 1)]
        dd = math.hypot(o['x_m'] - r['x_m'], o['y_m'] - r['y_m'])
        if best is None or dd < best[0]:
            best = (dd, a, b, r['t_s'])
dd, a, b, t = best
print(f"closest {a}-{b} {dd:.2f} m at {t:.1f} s")
for dt in (-20, -15, -10, -6, -4, -2, -1, 0):
    ra, rb = at(a, t + dt), at(b, t + dt)
    def brg(x, y):
        return (math.degrees(math.atan2(y['y_m'] - x['y_m'], y['x_m'] - x['x_m']) - x['psi_rad']) + 180) % 360 - 180
    rng = math.hypot(rb['x_m'] - ra['x_m'], rb['y_m'] - ra['y_m'])
    print(f"  {dt:4d}s rng {rng:5.1f}  {a} sees {b} at {brg(ra, rb):7.1f}  {b} sees {a} at {brg(rb, ra):7.1f}  u {ra['u_mps']:.2f}/{rb['u_mps']:.2f}")
def mode_at(v, t):
    m = None
    with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
        for sch, ch, msg in make_reader(f).iter_messages(topics=["/mode"]):
            if msg.log_time / 1e9 <= t:
                m = json.loads(msg.data)["mode"]
    return m
print(f"  modes at closest: {a}:{mode_at(a, t)} {b}:{mode_at(b, t)}")
