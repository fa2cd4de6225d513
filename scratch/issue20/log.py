"""Quick look at a vehicle log: modes, obstacles, stops.  usage: log.py DIR [vehicle...]"""
import json, sys, glob, os
from mcap.reader import make_reader
d = sys.argv[1]
vs = sys.argv[2:] or sorted(int(os.path.basename(p)[8:-5]) for p in glob.glob(f"{d}/vehicle-*.mcap"))
for v in vs:
    with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
        r = make_reader(f)
        nobs = None
        for sch, ch, m in r.iter_messages(topics=["/mode", "/obstacles", "/log"]):
            t = m.log_time / 1e9
            msg = json.loads(m.data)
            if ch.topic == "/mode":
                print(v, f"{t:7.1f} MODE", {k: msg[k] for k in msg if k not in ("timestamp",)})
            elif ch.topic == "/obstacles":
                ents = msg.get("entities", [])
                n = sum(len(e.get("cylinders", [])) + len(e.get("cubes", [])) for e in ents)
                if n != nobs:
                    cs = [(round(c["pose"]["position"]["y"],1), round(c["pose"]["position"]["x"],1), round(c["size"]["x"]/2,1)) for e in ents for c in e.get("cylinders", [])]
                    print(v, f"{t:7.1f} OBS n={n}", cs[:8])
                    nobs = n
            else:
                if msg.get("level", 0) >= 3 or "stop" in msg.get("message", ""):
                    print(v, f"{t:7.1f} LOG", msg.get("message", "")[:200])
