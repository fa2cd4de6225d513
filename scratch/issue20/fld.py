"""Plot dumped detour fields with the true obstacles.  usage: fld.py SCENARIO OUT.png t1 t2 ..."""
import sys, numpy as np, matplotlib; matplotlib.use("Agg")
import matplotlib.pyplot as plt
from autonomy.scenario import load_scenario
sc = load_scenario(sys.argv[1]); out = sys.argv[2]; ts = sys.argv[3:]
fig, axs = plt.subplots(1, len(ts), figsize=(9 * len(ts), 9))
for ax, t in zip(np.atleast_1d(axs), ts):
    d = np.load(f"/tmp/fld_{t}.npz"); T = d["T"]; o = d["origin"]; h = float(d["res"])
    n = o[0] + h * np.arange(T.shape[0]); e = o[1] + h * np.arange(T.shape[1])
    Tm = np.where(np.isfinite(T), T, np.nan)
    ax.contourf(e, n, Tm, 30, cmap="viridis"); ax.contour(e, n, Tm, 30, colors="k", linewidths=0.3)
    for c in d["obs"]:
        ax.add_patch(plt.Circle((c[1], c[0]), c[2], fill=False, color="r", lw=0.8))
        ax.add_patch(plt.Circle((c[1], c[0]), c[2] + c[3], fill=False, color="r", ls=":", lw=0.5))
    for ob in sc.obstacles:
        if hasattr(ob, "vertices"):
            v = np.array(ob.vertices + [ob.vertices[0]]); ax.plot(v[:, 1], v[:, 0], "w-", lw=2)
        else:
            ax.add_patch(plt.Circle((ob.center[1], ob.center[0]), ob.radius_m, fill=False, color="w", lw=2))
    p = d["pos"]; ax.plot(p[1], p[0], "m*", ms=15)
    ax.set_xlim(p[1] - 45, p[1] + 45); ax.set_ylim(p[0] - 45, p[0] + 45); ax.set_aspect("equal"); ax.set_title(f"t={t}")
fig.savefig(out, dpi=70)
