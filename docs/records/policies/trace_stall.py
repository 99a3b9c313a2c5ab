#!/usr/bin/env python3
"""Where a policy stalls after a re-placement: reads `vfaug eval --trace DIR` files and, per
episode, follows the end effector against the re-placed cube from the step the trigger fired.

usage: trace_stall.py OUT.png NAME=DIR/pre-grasp.jsonl [NAME=FILE ...]

For each file, prints for the really-perturbed episodes (successes and failures apart):
the horizontal and vertical distance of the palm to the cube at the end, the gripper's opening
and the last commanded grip, how many of the steps after the trigger the fingers were
commanded closed, the median speed of the end effector over the last 40 steps, how far the
cube was pushed after the re-placement and whether it was rolled onto another face. The plot
shows the horizontal distance to the cube against the steps since the re-placement.
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def rolled(q):
    """Whether the cube lies on another face than it started on: the angle (degrees) between
    its own z axis and the world's, quaternion (x, y, z, w) as the observation holds it."""
    x, y, _, _ = q
    # z component of the rotated z axis: 1 - 2(x^2 + y^2)
    c = max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))
    import math

    return math.degrees(math.acos(c))


def mode(e):
    """How a failed episode ends: `rolled` (the cube lies on another face), `hovering` (the palm
    over the untouched cube, more than 10 cm above it, within 5 cm horizontally), or `other`."""
    o = e["obs"][-1]
    rel = o[13:16]
    if rolled(o[9:13]) > 45:
        return "rolled"
    if rel[2] < -0.1 and (rel[0] ** 2 + rel[1] ** 2) ** 0.5 < 0.05:
        return "hovering"
    return "other"


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if xs else float("nan")


def summarise(name, eps, ax):
    rows = []
    for e in eps:
        if not e["perturbed"] or e["fired_at"] is None:
            continue
        f = e["fired_at"]
        obs, act = e["obs"], e["actions"]
        rel = [o[13:16] for o in obs[f:]]
        horiz = [(r[0] ** 2 + r[1] ** 2) ** 0.5 for r in rel]
        vert = [r[2] for r in rel]
        grip_cmd = [a[4] for a in act[f:]]
        ee = [o[0:3] for o in obs]
        tail = ee[-41:]
        speeds = [sum((b[i] - a[i]) ** 2 for i in range(3)) ** 0.5 for a, b in zip(tail, tail[1:])]
        rows.append(
            dict(
                success=e["success"],
                index=e["index"],
                fired=f,
                left=len(obs) - f,
                horiz=horiz[-1],
                vert=vert[-1],
                min_horiz=min(horiz),
                opening=obs[-1][5],
                grip=grip_cmd[-1],
                closed=sum(g > 0 for g in grip_cmd) / max(1, len(grip_cmd)),
                speed=median(speeds),
                tilt=rolled(obs[-1][9:13]),
                pushed=sum((obs[-1][6 + i] - obs[f][6 + i]) ** 2 for i in range(3)) ** 0.5,
            )
        )
        ax.plot(
            range(len(horiz)),
            [h * 100 for h in horiz],
            color="tab:green" if e["success"] else "tab:red",
            alpha=0.35 if e["success"] else 0.8,
            lw=0.8,
        )
    fails = [e for e in eps if e["perturbed"] and not e["success"]]
    counts = {m: sum(mode(e) == m for e in fails) for m in ("rolled", "hovering", "other")}
    n = sum(1 for e in eps if e["perturbed"])
    print(f"{name}: {n - len(fails)}/{n} really perturbed succeed; failures: {counts}")
    for ok in (True, False):
        rs = [r for r in rows if r["success"] == ok]
        if not rs:
            continue
        print(f"{name}: {'successes' if ok else 'failures'} {len(rs)}")
        print(f"  rolled onto another face (z axis > 45 deg from up): {sum(r['tilt'] > 45 for r in rs)}")
        for k in ("left", "horiz", "vert", "min_horiz", "opening", "grip", "closed", "speed", "pushed"):
            v = [r[k] for r in rs]
            print(f"  {k:<10} median {median(v):8.4f}  min {min(v):8.4f}  max {max(v):8.4f}")
        if not ok:
            for r in rs:
                print(
                    "   episode {index:>3}: fired {fired:>3}, {left:>3} steps left; end: "
                    "{horiz:.3f} m off horizontally, {vert:+.3f} m vertically (closest "
                    "{min_horiz:.3f}), opening {opening:.3f}, grip command {grip:+.2f}, closed "
                    "{closed:.0%} of the steps, speed {speed:.4f} m/step; cube pushed {pushed:.3f} m, "
                    "its z axis {tilt:.0f} deg from up".format(**r)
                )
    ax.set_title(name)
    ax.set_xlabel("control steps since the re-placement")
    ax.set_ylabel("palm to cube, horizontal (cm)")
    ax.set_yscale("symlog", linthresh=1)
    return rows


def main():
    out, specs = sys.argv[1], sys.argv[2:]
    fig, axes = plt.subplots(1, len(specs), figsize=(5 * len(specs), 3.6), squeeze=False)
    for ax, spec in zip(axes[0], specs):
        name, path = spec.split("=", 1)
        summarise(name, load(path), ax)
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main()
