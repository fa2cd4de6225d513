"""Compare bench JSONs on their common seeds.  usage: cmpsub.py A.json B.json [C.json ...]"""
import json, sys, statistics
ds = [{r["seed"]: r for r in json.load(open(p))["runs"]} for p in sys.argv[1:]]
common = sorted(set.intersection(*[set(d) for d in ds]))
def stats(d):
    rs = [d[s] for s in common]
    sep = [r["min_separation_m"] for r in rs if r["min_separation_m"] is not None]
    return dict(runs=len(rs), passed=sum(r["passed"] for r in rs), contacts=sum(r["collisions"] for r in rs),
                contact_runs=sum(r["collisions"] > 0 for r in rs),
                rock_runs=sum(1 for r in rs if r["min_clearance_m"] is not None and r["min_clearance_m"] <= 0),
                sep_lt3=sum(s < 3 for s in sep), sep_lt1=sum(s < 1 for s in sep), med_sep=round(statistics.median(sep), 2),
                goal=sum(r["ending"] == "goal" for r in rs), stop=sum(r["ending"] == "stop" for r in rs),
                neither=sum(r["ending"] == "neither" for r in rs), errors=sum(r["error"] is not None for r in rs),
                relax_speed=sum(r["relaxations"].get("speed", 0) for r in rs), safe_stops=sum(r["safe_stops"] for r in rs),
                wall=round(sum(r["wall_time_s"] for r in rs)))
S = [stats(d) for d in ds]
for k in S[0]:
    print(f"{k:14s}" + "".join(f"{str(s[k]):>10s}" for s in S))
if len(ds) >= 2:
    a, b = ds[0], ds[-1]
    for s in common:
        if a[s]["passed"] != b[s]["passed"]:
            print(s, a[s]["kind"], "A", "pass" if a[s]["passed"] else a[s]["failures"][:1], "| B", "pass" if b[s]["passed"] else b[s]["failures"][:1])
