"""At each probed run's closest approach: sigma spread, slot-to-slot distance, modes.  usage: pall.py DIR seeds..."""
import json, sys, bisect, math, glob, os
from mcap.reader import make_reader
d = sys.argv[1]
for s in sys.argv[2:]:
    r = f"{d}/r{s}"
    try:
        summ = json.load(open(f"{r}/summary.json")); rows = [x for x in json.load(open(f"{r}/probe.json")) if x["preds"] is not None]
    except Exception as e:
        print(s, "missing", e); continue
    at = summ.get("min_separation_at")
    if not at or summ["min_separation_m"] >= 3:
        print(s, f"sep {summ['min_separation_m']:.2f} clear {summ['min_clearance_m']}  (rock)"); continue
    t, (a, b) = at["t_s"], at["vehicles"]
    by = {}
    for x in rows: by.setdefault(x["v"], []).append(x)
    def q(v, tt):
        if v not in by: return None
        ts = [x["t"] for x in by[v]]; i = bisect.bisect_left(ts, tt)
        return by[v][min(i, len(ts) - 1)] if ts and abs(ts[min(i, len(ts)-1)] - tt) < 3 else None
    modes = {}
    for v in (a, b):
        with open(f"{r}/vehicle-{v}.mcap", "rb") as f:
            m = None
            for sch, ch, msg in make_reader(f).iter_messages(topics=["/mode"]):
                if msg.log_time / 1e9 <= t: m = json.loads(msg.data)
            modes[v] = (m["mode"], m["pattern"][:5]) if m else None
    line = f"{s} sep {summ['min_separation_m']:.2f} t {t:.0f} {a}-{b} modes {modes[a]} {modes[b]}"
    for dt in (-20, -10, -5, 0):
        qa, qb = q(a, t + dt), q(b, t + dt)
        if qa is None or qb is None: line += f" | {dt}: coast"; continue
        slot = math.hypot(qa["ref"][0] - qb["ref"][0], qa["ref"][1] - qb["ref"][1])
        line += f" | {dt}: dsig {qa['sigma'] - qb['sigma']:+5.1f} slotd {slot:5.1f} estd {math.hypot(qa['est'][0]-qb['est'][0], qa['est'][1]-qb['est'][1]):5.1f}"
    print(line)
