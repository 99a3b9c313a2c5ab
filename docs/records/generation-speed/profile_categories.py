#!/usr/bin/env python3
"""Where the main job's time goes: perf samples of `vfaug generate --in-process`, grouped.

    perf record -F 499 -g --call-graph dwarf,16384 -o perf.data \
        target/release/vfaug generate --in-process --out /tmp/g --quiet
    perf script -i perf.data -F comm,ip,sym > perf.txt
    python3 docs/records/generation-speed/profile_categories.py perf.txt

Each sample is charged to the first category (in the order below) any frame of its stack
matches, so replayed physics counts as replay, not as physics. Prints a Markdown table.
"""
import re
import sys

# (category, pattern on a frame's symbol), first match wins.
CATEGORIES = [
    ("planning (trajectory optimizer)", re.compile(r"planner|plan_grasp")),
    ("replay to the perturbation step", re.compile(r"replay_to")),
    # The copy of the physics a snapshot takes is `Physics as Clone`, inlined into the watch hook.
    ("saving and restoring snapshots", re.compile(r"[Ss]napshot|starts..Starts|postcard|Physics as core..clone")),
    ("MCAP writing and encoding", re.compile(r"dataset..writer|DatasetWriter|mcap|lz4|cdr|scene|render")),
    ("velocity field", re.compile(r"VelocityField|field..|GraspLaw")),
    ("start draws (clearance checks)", re.compile(r"clear_of|clearance_at|perturbed_start|replacement_pose")),
    ("physics: demonstrations", re.compile(r"generate_demo|demos..execute")),
    ("physics: rollouts", re.compile(r"rollout")),
]


def samples(path):
    stack = []
    with open(path, errors="replace") as f:
        for line in f:
            if not line.strip():
                if stack:
                    yield stack
                stack = []
            elif line.startswith((" ", "\t")):
                stack.append(line.strip())
            else:
                stack = []
    if stack:
        yield stack


def main():
    counts = {}
    total = 0
    for st in samples(sys.argv[1]):
        total += 1
        cat = "other (process start, allocation, I/O)"
        for name, pat in CATEGORIES:
            if any(pat.search(fr) for fr in st):
                cat = name
                break
        counts[cat] = counts.get(cat, 0) + 1
    print(f"| part | share of samples ({total}) |")
    print("|---|---|")
    for name, _ in CATEGORIES + [("other (process start, allocation, I/O)", None)]:
        if name in counts:
            print(f"| {name} | {100 * counts[name] / total:.1f} % |")


if __name__ == "__main__":
    main()
