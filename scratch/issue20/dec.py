"""Decisions and events from a vehicle log.  usage: dec.py DIR V [t0 t1]"""
import json, sys
from mcap.reader import make_reader
d, v = sys.argv[1], sys.argv[2]
t0, t1 = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) > 4 else (0, 1e9)
with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
    for sch, ch, m in make_reader(f).iter_messages(topics=["/decision"]):
        t = m.log_time / 1e9
        if t0 <= t <= t1:
            print(f"{t:7.1f}", m.data.decode()[:300])
