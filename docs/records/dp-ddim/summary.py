# Prints the pilot's table from its evaluation summaries (ev-dp-s<seed>-n<steps>.json beside it).
import json, glob, math, os, re, sys
def wilson(k, n, z=1.959964):
    if n == 0: return (0, 1)
    p = k/n; d = 1+z*z/n; c = p+z*z/(2*n); h = z*math.sqrt(p*(1-p)/n+z*z/(4*n*n)); return ((c-h)/d, (c+h)/d)
rows = {}
for f in sorted(glob.glob(os.path.join(os.path.dirname(os.path.abspath(__file__)), 'ev-dp-s*-n*.json'))):
    m = re.search(r's(\d)-n(\d+)', f); s, n = int(m[1]), int(m[2])
    txt = open(f).read().strip()
    if not txt: continue
    j = json.loads(txt.splitlines()[-1])
    rows.setdefault(n, {})[s] = ({c['trigger']: (c['perturbed_successes'], c['perturbed_episodes']) for c in j['steps']}, j['seconds'])
for n in sorted(rows):
    tot = {}
    line = [f"| {n} |"]
    for s in sorted(rows[n]):
        cells, sec = rows[n][s]
        line.append(" ".join(f"{k}/{m}" for k, m in cells.values()) + f" ({sec:.0f} s) |")
        for t, (k, m) in cells.items():
            a = tot.setdefault(t, [0, 0]); a[0] += k; a[1] += m
    allk = sum(v[0] for v in tot.values()); alln = sum(v[1] for v in tot.values())
    line += [f"{k}/{m} [{wilson(k,m)[0]:.3f}, {wilson(k,m)[1]:.3f}] |" for k, m in tot.values()]
    line.append(f"{allk}/{alln} |")
    print(" ".join(line))
