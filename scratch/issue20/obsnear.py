"""A vehicle's mapped circles near a point over time.  usage: obsnear.py DIR V X Y R t0 t1"""
import json, sys, math
from mcap.reader import make_reader
d, v, X, Y, R, t0, t1 = sys.argv[1], sys.argv[2], *map(float, sys.argv[3:8])
with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
    for sch, ch, m in make_reader(f).iter_messages(topics=["/obstacles", "/log"]):
        t = m.log_time / 1e9
        if not t0 <= t <= t1: continue
        msg = json.loads(m.data)
        if ch.topic == "/log":
            if "clear" in msg.get("message", ""): print(f"{t:7.1f} LOG {msg['message']}")
            continue
        cs = [(round(c["pose"]["position"]["y"],1), round(c["pose"]["position"]["x"],1), round(c["size"]["x"]/2,1)) for e in msg.get("entities", []) for c in e.get("cylinders", [])]
        near = [c for c in cs if math.hypot(c[0]-X, c[1]-Y) < R]
        print(f"{t:7.1f} n={len(cs)} near={near}")
