"""Every /log line of a vehicle in a window.  usage: logs.py DIR V t0 t1"""
import json, sys
from mcap.reader import make_reader
d, v, t0, t1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
    for sch, ch, m in make_reader(f).iter_messages(topics=["/log"]):
        t = m.log_time / 1e9
        if t0 <= t <= t1:
            print(f"{t:7.1f}", json.loads(m.data).get("message", "")[:250])
