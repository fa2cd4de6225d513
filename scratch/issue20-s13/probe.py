"""Each vehicle's view of its neighbours at each re-plan in [t0, t1].  usage: probe.py SCEN.toml OUT t0 t1
Writes OUT/probe.json rows: t, v, est (x, y, psi, u), preds [(id, reported_t, first, last)], sep_now, relaxation."""
import json, sys
from pathlib import Path
import numpy as np
import autonomy.vehicle.loop as L
import autonomy.control.mpc as M
from autonomy.scenario import load_scenario
from autonomy.sim import run_scenario
from autonomy.lookup.tables import ensure_tables
from vehicle_model import load_vehicle_params
scen, out, t0, t1 = sys.argv[1], Path(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
rows = []
orig = L.steer
def steer(controller, t_s, est, reference, context, board):
    if not (t0 <= t_s <= t1):
        return orig(controller, t_s, est, reference, context, board)
    lp = sys._getframe(1).f_locals["self"]; me = lp.id
    seen = []
    def wrapped():
        ctx = context() if callable(context) else context
        seen.append(ctx)
        return ctx
    dec, cmd = orig(controller, t_s, est, reference, wrapped if callable(context) else context, board)
    ctx = seen[0] if seen else (None if callable(context) else context)
    preds = None if ctx is None else [(n.vehicle_id, n.reported_t_s, n.positions_ne_m[0].tolist(), n.positions_ne_m[-1].tolist()) for n in ctx.neighbours]
    rows.append(dict(t=t_s, v=me, est=[est.x_m, est.y_m, est.psi_rad, est.u_mps], preds=preds,
                     sigma=lp.progress.sigma_m, ref=list(getattr(reference, 'start_ne_m', (0, 0))), status=str(dec.status), relax=str(dec.relaxation), rpm=dec.rpm, rud=dec.rudder_rad))
    return dec, cmd
L.steer = steer
res = run_scenario(load_scenario(Path(scen)), load_vehicle_params(), ensure_tables(), out, plot=False)
json.dump(rows, open(out / "probe.json", "w"))
print(res.summary["min_separation_m"], res.summary.get("min_separation_at"))
