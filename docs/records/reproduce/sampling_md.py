#!/usr/bin/env python3
"""The sampling study's equal-budget table as the README and docs/sampling.md show it, from
`vfaug reproduce --study sampling`'s results.json (its pooled equal-budget cells).

usage: sampling_md.py [docs/sampling-results.json]
"""
import json
import sys

from table1_md import cell  # beside this file: the same cell format as Table I's

COLS = ["t=0", "t=30", "t=50", "t=70", "pre-grasp", "grasp", "closing"]


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "docs/sampling-results.json"
    r = json.load(open(path))
    pooled = {}
    for c in r["equal_budget_pooled"]:
        pooled[(c["policy"], c["strategy"], c["trigger"])] = c
    print("| policy | strategy (transitions) | " + " | ".join(COLS) + " |")
    print("|---|---|" + "---|" * len(COLS))
    for policy in ("mlp", "dp"):
        arms = {s for (p, s, _) in pooled if p == policy}
        # Ranked as the study ranks them: the field strategies by success at the closing
        # trigger, then rnd last.
        def rank(s):
            c = pooled.get((policy, s, "closing"))
            return (s == "rnd", -(c["perturbed_success_rate"] if c else 0))
        for s in sorted(arms, key=rank):
            any_cell = next(c for (p, st, _), c in pooled.items() if p == policy and st == s)
            seeds = len(any_cell.get("seeds", []))
            cells = [cell(pooled[(policy, s, t)]) if (policy, s, t) in pooled else "" for t in COLS]
            print(f"| {policy.upper()} ({seeds} seeds) | {s} ({any_cell['transitions']:,}) | "
                  + " | ".join(cells) + " |")
    print(f"\nwall time {r['seconds'] / 60:.1f} min; timing {r.get('timing')}")


if __name__ == "__main__":
    main()
