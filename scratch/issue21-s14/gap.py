"""Gap estimate between the map's circles nearest O2 (300,38) r25 and O3 (320,-22) r24 over time."""
import glob, math, sys
from bridge.flightlog.reader import read_log
from autonomy.flightlog.topics import obstacles_from_payload
O2, O3 = (300.0, 38.0), (320.0, -22.0)
def nearest(circles, c):
    return [k for k in circles if math.dist(k.center_ne_m, c) < 30.0]
for d in sys.argv[1:]:
    for vid in (1, 2, 3):
        paths = sorted(glob.glob(f"{d}/vehicle-{vid}*.mcap")) or sorted(glob.glob(f"{d}/vehicle-{vid}/log/*.mcap"))
        out = []
        for path in paths:
            for m in read_log(path, ["/obstacles"]):
                if not 170 <= m.t_s <= 235: continue
                cs = obstacles_from_payload(m.payload)
                a, b = nearest(cs, O2), nearest(cs, O3)
                if not a or not b: continue
                # the min surface-to-surface gap over the parts near each
                g = min(math.dist(x.center_ne_m, y.center_ne_m) - x.radius_m - y.radius_m for x in a for y in b)
                out.append((round(m.t_s), round(g - 8.0, 1), len(a), len(b)))
        # print thinned
        last=None; s=[]
        for t,g,na,nb in out:
            if last is None or t - last >= 3: s.append(f"{t}:{g}({na},{nb})"); last=t
        print(d.split('/')[-1], vid, " ".join(s))
