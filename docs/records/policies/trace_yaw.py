#!/usr/bin/env python3
"""How fast a policy turns the gripper to a re-placed cube: reads `vfaug eval --trace DIR` files
and follows, per really-perturbed episode, the yaw error between the gripper and the cube's
nearest face from the step the trigger fired.

usage: trace_yaw.py OUT.png NAME=DIR/pre-grasp.jsonl [NAME=FILE ...]

For each file, prints:
- the median yaw error (degrees, modulo the cube's 90° symmetry) the step before the
  re-placement, at it, and every 3 steps after it;
- where the palm first comes below 6 cm (3.5 cm above the cube's centre): the horizontal offset
  from the cube and the yaw error there, for the episodes whose cube the fingers tilted
  (a roll or pitch component of the quaternion above 0.02 after the trigger) and the rest apart;
- the episodes with a burst of saturated actions (3 of the 4 motion components at the action
  box's edge) and how many of them failed.
The plot shows the median yaw error against the steps since the re-placement.
"""
import json
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Layout v2 (docs/dataset.md): ee_pos 0..3, ee_yaw_cos_sin 3..5, cube_quat 9..13 (x, y, z, w),
# cube_rel_ee 13..16.
EE_Z, COS, SIN, QUAT, REL = 2, 3, 4, 9, 13
QUARTER = math.pi / 2


def load(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def yaw_error(o):
    """Gripper yaw minus the cube's, wrapped to the nearest face: degrees in [-45, 45)."""
    ee = math.atan2(o[SIN], o[COS])
    x, y, z, w = o[QUAT : QUAT + 4]
    cube = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    e = (ee - cube + QUARTER / 2) % QUARTER - QUARTER / 2
    return math.degrees(e)


def tilted(o):
    return max(abs(o[QUAT]), abs(o[QUAT + 1])) > 0.02


def saturated(a):
    return sum([abs(a[0]) > 0.0095, abs(a[1]) > 0.0095, abs(a[2]) > 0.0095, abs(a[3]) > 0.1]) >= 3


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if xs else float("nan")


def summarize(name, eps):
    eps = [d for d in eps if d.get("perturbed") and d.get("fired_at") is not None]
    curve = []
    for k in range(0, 31):
        errs = [abs(yaw_error(d["obs"][d["fired_at"] + k])) for d in eps if d["fired_at"] + k < d["steps"]]
        curve.append(median(errs))
    before = median([abs(yaw_error(d["obs"][d["fired_at"] - 1])) for d in eps])
    print(f"{name}: {len(eps)} really perturbed, {sum(not d['success'] for d in eps)} failed")
    print(f"  yaw error (median, degrees): before {before:.1f}, at the re-placement {curve[0]:.1f}, "
          f"then every 3 steps {[round(c, 1) for c in curve[3::3][:6]]}")
    for tilt in (False, True):
        rows = []
        for d in eps:
            f = d["fired_at"]
            if any(tilted(o) for o in d["obs"][f:]) != tilt:
                continue
            t = next((t for t in range(f, d["steps"]) if d["obs"][t][EE_Z] < 0.06), None)
            if t is None:
                continue
            o = d["obs"][t]
            rows.append((1000 * math.hypot(o[REL], o[REL + 1]), abs(yaw_error(o))))
        if rows:
            print(f"  {'tilted' if tilt else 'upright'} ({len(rows)}): at the palm's first pass below 6 cm "
                  f"offset median {median([r[0] for r in rows]):.1f} mm (max {max(r[0] for r in rows):.1f}), "
                  f"yaw error median {median([r[1] for r in rows]):.1f}° (max {max(r[1] for r in rows):.1f})")
    sat = [d for d in eps if any(saturated(a) for a in d["actions"][d["fired_at"]:])]
    print(f"  saturated bursts after the trigger: {len(sat)} episodes, {sum(not d['success'] for d in sat)} of them failed")
    return curve


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    fig, ax = plt.subplots(figsize=(7, 4))
    for arg in sys.argv[2:]:
        name, path = arg.split("=", 1)
        curve = summarize(name, load(path))
        ax.plot(range(len(curve)), curve, label=name)
    ax.set_xlabel("control steps since the re-placement")
    ax.set_ylabel("median |yaw error| to the cube's nearest face (°)")
    ax.set_title("Turning to a re-placed cube (pre-grasp trigger)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(sys.argv[1], dpi=120)


if __name__ == "__main__":
    main()
