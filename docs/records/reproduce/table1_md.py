#!/usr/bin/env python3
"""Table I as the README shows it, from `vfaug reproduce`'s results.json (its pooled cells).

usage: table1_md.py [docs/reproduce-results.json]
"""
import json
import sys

COLS = ["t=0", "t=30", "t=70", "pre-grasp", "grasp", "closing"]
ROWS = [("mlp", "w/o aug"), ("mlp", "w/ aug"), ("mlp", "rnd"), ("dp", "w/o aug"), ("dp", "w/ aug"),
        ("dp", "rnd"), ("scripted", "reference"), ("field", "reference")]


def cell(c):
    k, n = c["perturbed_successes"], c["perturbed_episodes"]
    if n == 0:
        return "— (0/0)"
    return f"{k / n:.2f} [{c['perturbed_ci_low']:.2f}, {c['perturbed_ci_high']:.2f}] {k}/{n}"


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "docs/reproduce-results.json"
    r = json.load(open(path))
    pooled = {(c["policy"], c["dataset"], c["trigger"]): c for c in r["pooled"]}
    # The reference controllers are not trained, so their cells are per-"seed" only.
    for c in r["cells"]:
        if c["dataset"] == "reference":
            pooled.setdefault((c["policy"], c["dataset"], c["trigger"]), c)
    print("| | " + " | ".join(COLS) + " |")
    print("|---|" + "---|" * len(COLS))
    for policy, dataset in ROWS:
        name = f"{policy.upper()} {dataset}" if dataset != "reference" else f"{policy} (reference)"
        cells = [cell(pooled[(policy, dataset, t)]) if (policy, dataset, t) in pooled else "" for t in COLS]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\nwall time {r['seconds'] / 60:.1f} min; DP {r.get('dp')}")


if __name__ == "__main__":
    main()
