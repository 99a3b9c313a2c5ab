import json, math, os
def wilson(k, n, z=1.959964):
    if n == 0: return (0.0, 1.0)
    p = k/n; d = 1+z*z/n; c = p+z*z/(2*n); h = z*math.sqrt(p*(1-p)/n+z*z/(4*n*n))
    return ((c-h)/d, (c+h)/d)
os.chdir('/work/runs/s30')
T = ['pre-grasp', 'grasp', 'closing']
def load(f):
    j = json.loads(open(f).read().strip().splitlines()[-1])
    return {c['trigger']: (c['perturbed_successes'], c['perturbed_episodes']) for c in j['steps']}, j['seconds']
for pre, title in [('eval', 'held-out episodes (eval seed 7)'), ('t1', "Table I's episodes (eval seed 0)")]:
    print(f'\n{title}\n')
    print('| action horizon | seed | ' + ' | '.join(T) + ' | seconds |')
    print('|---|---|' + '---|' * len(T) + '---|')
    for ah in ['ah4', 'ah1']:
        tot = {t: [0, 0] for t in T}
        for s in range(3):
            try: cells, secs = load(f'{pre}-s{s}-{ah}.json')
            except Exception: continue
            for t in T:
                k, n = cells[t]; tot[t][0] += k; tot[t][1] += n
            print(f'| {ah[2:]} | {s} | ' + ' | '.join(f'{cells[t][0]}/{cells[t][1]}' for t in T) + f' | {secs:.0f} |')
        def f(k, n):
            lo, hi = wilson(k, n); return f'{k}/{n} ({k/n:.3f} [{lo:.2f}, {hi:.2f}])'
        K = sum(v[0] for v in tot.values()); N = sum(v[1] for v in tot.values())
        print(f'| **{ah[2:]}** | pooled | ' + ' | '.join(f(*tot[t]) for t in T) + f' | all three: {K}/{N} |')
