"""Compare bench logs (pass/FAIL per seed) on common seeds.  usage: cmplog.py A.log B.log ..."""
import re, sys
def parse(f):
    d={}
    for l in open(f):
        m=re.match(r"\s+seed (\d+) \S+: (\w+)",l)
        if m: d[int(m[1])]=m[2]
    return d
A=[parse(f) for f in sys.argv[1:]]
common=sorted(set.intersection(*[set(a) for a in A]))
print(len(common), [sum(a[s]=='pass' for s in common) for a in A])
