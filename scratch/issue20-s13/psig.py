"""sigma, position, ref per vehicle every 4 s from probe.json.  usage: psig.py OUT t0 t1"""
import json, bisect, sys
rows=[r for r in json.load(open(sys.argv[1]+'/probe.json')) if r['preds'] is not None]
by={}
for r in rows: by.setdefault(r['v'],[]).append(r)
def at(v,t):
    ts=[r['t'] for r in by[v]]; return by[v][min(bisect.bisect_left(ts,t),len(ts)-1)]
for t in range(int(sys.argv[2]),int(sys.argv[3]),4):
    print(t, " ".join(f"v{v}: sig {at(v,t)['sigma']:6.1f} pos ({at(v,t)['est'][0]:6.1f},{at(v,t)['est'][1]:6.1f}) ref ({at(v,t)['ref'][0]:6.1f},{at(v,t)['ref'][1]:6.1f}) u {at(v,t)['est'][3]:.2f}" for v in sorted(by)))
