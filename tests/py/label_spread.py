"""Label consistency of a vfaug dataset: how different the action labels of near-equal
observations are. A policy is a function of its observation, so two near-equal observations with
different labels are a contradiction it can only average.

Reads the file with Python's mcap readers and whatever observation layout it has (the fields
a policy of that layout sees), so datasets of older layouts can be compared with new ones.

Two steps are near-equal when every observation dimension, scaled by its range over the dataset,
differs by at most EPS (default 0.005: 2.5 mm of a 0.5 m workspace). Pairs are found by hashing
each step into the grid cell of size EPS (and its neighbours along no axis: an approximation
that finds most, not all, pairs; it is the same for every dataset compared).

usage: label_spread.py DATASET.mcap [--source field|demo|rnd|all] [--eps 0.005] [--json]
prints one JSON line: pairs, the median / p95 / max of |Δ position label| (mm), the share of
pairs whose grip labels differ by ≥ 1 or whose position labels differ by ≥ 5 mm (conflicts)."""
import argparse
import json
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def flat(msg, names):
    out = []
    for n in names:
        v = getattr(msg, n)
        out.extend(v if isinstance(v, (list, tuple)) else [v])
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--source", default="field")
    ap.add_argument("--eps", type=float, default=0.005)
    a = ap.parse_args()
    sources, obs, act, ep_of = [], [], [], []
    layout = None
    with open(a.dataset, "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in r.iter_decoded_messages(topics=["/vfaug/episode", "/vfaug/step"]):
            if ch.topic == "/vfaug/episode":
                sources.append(m.source)
            else:
                if layout is None:
                    layout = [s for s in m.observation.__slots__] if hasattr(
                        m.observation, "__slots__") else sorted(vars(m.observation))
                if a.source != "all" and sources[m.episode] != a.source:
                    continue
                obs.append(flat(m.observation, layout))
                act.append(flat(m.action, ["delta_pos", "delta_yaw", "grip"]))
                ep_of.append(m.episode)
    if not obs:
        print(json.dumps({"dataset": a.dataset, "source": a.source, "steps": 0}))
        return
    obs = np.asarray(obs, dtype=np.float64)
    act = np.asarray(act, dtype=np.float64)
    lo, hi = obs.min(0), obs.max(0)
    span = np.where(hi - lo > 1e-9, hi - lo, 1.0)
    cell = np.floor((obs - lo) / span / a.eps).astype(np.int64)
    order = np.lexsort(cell.T[::-1])
    cell_sorted = cell[order]
    same = np.all(cell_sorted[1:] == cell_sorted[:-1], axis=1)
    # Runs of equal cells: compare every member with the run's first members (at most 32).
    dpos, dgrip = [], []
    start = 0
    n = len(order)
    for i in range(1, n + 1):
        if i < n and same[i - 1]:
            continue
        idx = order[start:i]
        if len(idx) > 1:
            heads = idx[:32]
            for h_i, h in enumerate(heads):
                others = idx[h_i + 1:]
                near = np.all(np.abs(obs[others] - obs[h]) / span <= a.eps, axis=1)
                o = others[near]
                if len(o):
                    dpos.extend(np.linalg.norm(act[o, :3] - act[h, :3], axis=1))
                    dgrip.extend(np.abs(act[o, 4] - act[h, 4]))
        start = i
    dpos = np.asarray(dpos) * 1e3
    dgrip = np.asarray(dgrip)
    res = {
        "dataset": a.dataset,
        "source": a.source,
        "observation_fields": layout,
        "steps": int(n),
        "eps": a.eps,
        "pairs": int(len(dpos)),
    }
    if len(dpos):
        conflict = (dgrip >= 1.0) | (dpos >= 5.0)
        res.update({
            "dpos_mm_median": float(np.median(dpos)),
            "dpos_mm_p95": float(np.percentile(dpos, 95)),
            "dpos_mm_max": float(dpos.max()),
            "dgrip_p95": float(np.percentile(dgrip, 95)),
            "conflicting_pairs": int(conflict.sum()),
            "conflict_share": float(conflict.mean()),
        })
    print(json.dumps(res))


if __name__ == "__main__":
    sys.exit(main())
