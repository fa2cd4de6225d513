"""Side by side: bench robustness JSONs.  usage: cmpj.py A.json [B.json ...]"""
import json, sys, statistics
ds = [json.load(open(p)) for p in sys.argv[1:]]
def row(name, f):
    print(f"{name:28s}" + "".join(f"{str(f(d)):>12s}" for d in ds))
print(f"{'':28s}" + "".join(f"{p.split('/')[-1][:11]:>12s}" for p in sys.argv[1:]))
row("runs", lambda d: d["totals"]["runs"])
row("passed", lambda d: d["totals"]["passed"])
row("contacts", lambda d: d["totals"]["contacts"])
row("runs with contact", lambda d: d["totals"]["runs_with_contact"])
row("rock contact runs", lambda d: sum(1 for r in d["runs"] if (r["min_clearance_m"] is not None and r["min_clearance_m"] <= 0)))
row("runs < 3 m", lambda d: sum(1 for r in d["runs"] if r["min_separation_m"] is not None and r["min_separation_m"] < 3))
row("runs < 1 m", lambda d: sum(1 for r in d["runs"] if r["min_separation_m"] is not None and r["min_separation_m"] < 1))
row("median min sep", lambda d: round(statistics.median([r["min_separation_m"] for r in d["runs"] if r["min_separation_m"] is not None]), 2))
row("goal", lambda d: d["totals"]["goal_reached"])
row("declared stop", lambda d: d["totals"]["declared_stop"])
row("neither", lambda d: d["totals"]["neither"])
row("safe stops", lambda d: d["totals"]["safe_stops"])
row("aborts", lambda d: d["totals"]["aborts"])
row("errors", lambda d: d["totals"]["errors"])
row("wall s", lambda d: round(d["wall_time_s"]))
if len(ds) == 2:
    a = {r["seed"]: r for r in ds[0]["runs"]}; b = {r["seed"]: r for r in ds[1]["runs"]}
    for s in sorted(a):
        if s in b and a[s]["passed"] != b[s]["passed"]:
            print(s, a[s]["scenario"], "A", "pass" if a[s]["passed"] else a[s]["failures"], "| B", "pass" if b[s]["passed"] else b[s]["failures"])
