"""Position, heading, speed and decision every STEP s.  usage: trace.py DIR V t0 t1 [step]"""
import json, sys
from mcap.reader import make_reader
d, v, t0, t1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
step = float(sys.argv[5]) if len(sys.argv) > 5 else 2.0
est, nxt = {}, t0
def r(x, n=2): return None if x is None else round(x, n)
with open(f"{d}/vehicle-{v}.mcap", "rb") as f:
    for s, ch, m in make_reader(f).iter_messages(topics=["/decision", "/estimate"]):
        t = m.log_time / 1e9
        if not t0 <= t <= t1: continue
        x = json.loads(m.data)
        if ch.topic == "/estimate": est = x; continue
        if t < nxt: continue
        nxt = t + step
        print(f"{t:6.1f} pos {r(est.get('x_m'),1)} {r(est.get('y_m'),1)} psi {r(est.get('psi_rad'))} u {r(est.get('u_mps'))} | {x.get('status')} {x.get('relaxation')} rpm {r(x.get('rpm'),0)} rud {r(x.get('rudder_rad'))} nf {x.get('n_feasible')} {x.get('reason')} safety {r(x.get('safety_m'))}")
