"""Environment steps per second from Python, one env and vectorised, against `vfaug eval` on the
same episodes, in one run (ratios; the machine is shared, so each figure is a median of repeats).

    python python/bench.py [--episodes 64] [--repeats 3] [--vfaug target/release/vfaug]

Every arm runs the scripted grasp on episodes 0..N-1 of the same trigger, so they step the same
control steps; `vfaug eval` runs it in-process (one core) and on its worker pool.
"""

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path


import vfaug


def single(episodes, pert, seed):
    env = vfaug.CubeLiftEnv(pert, run_seed=seed)
    steps = 0
    t = time.perf_counter()
    for i in range(episodes):
        env.reset(seed=i)
        while True:
            _, _, term, trunc, _ = env.step(env.expert_action("scripted"))
            steps += 1
            if term or trunc:
                break
    return steps, time.perf_counter() - t


def vectorised(episodes, pert, seed, n):
    t = time.perf_counter()
    cells = vfaug.evaluate("scripted", [pert], episodes, run_seed=seed, num_envs=n)
    return cells[0], time.perf_counter() - t


def vfaug_eval(binary, episodes, pert, seed, pool):
    args = [binary, "eval", "--model", "scripted", "--perturb-steps", "--triggers", pert,
            "--episodes", str(episodes), "--seed", str(seed), "--json", "--per-episode", "--quiet"]
    if not pool:
        args.append("--in-process")
    t = time.perf_counter()
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    dt = time.perf_counter() - t
    cell = json.loads(out.strip().splitlines()[-1])["steps"][0]
    return sum(e["steps"] for e in cell["per_episode"]), dt


def main():
    root = Path(__file__).resolve().parents[1]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--trigger", default="grasp")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--vfaug", default=str(root / "target" / "release" / "vfaug"))
    p.add_argument("--json", action="store_true")
    a = p.parse_args()

    rates = {k: [] for k in ["python_single", "python_vector", "vfaug_eval_in_process", "vfaug_eval_pool"]}
    steps_ref = None
    for _ in range(a.repeats):
        steps, dt = single(a.episodes, a.trigger, a.seed)
        rates["python_single"].append(steps / dt)
        steps_ref = steps
        cell, dt = vectorised(a.episodes, a.trigger, a.seed, a.envs)
        rates["python_vector"].append(steps / dt)
        s, dt = vfaug_eval(a.vfaug, a.episodes, a.trigger, a.seed, pool=False)
        assert s == steps, f"vfaug eval stepped {s} control steps, the Python env {steps}"
        rates["vfaug_eval_in_process"].append(s / dt)
        s, dt = vfaug_eval(a.vfaug, a.episodes, a.trigger, a.seed, pool=True)
        rates["vfaug_eval_pool"].append(s / dt)
    med = {k: statistics.median(v) for k, v in rates.items()}
    out = {
        "episodes": a.episodes,
        "control_steps": steps_ref,
        "repeats": a.repeats,
        "envs": a.envs,
        "steps_per_s_median": med,
        "single_over_eval_in_process": med["python_single"] / med["vfaug_eval_in_process"],
        "vector_over_eval_in_process": med["python_vector"] / med["vfaug_eval_in_process"],
        "vector_over_eval_pool": med["python_vector"] / med["vfaug_eval_pool"],
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{steps_ref} control steps of the scripted grasp, {a.episodes} episodes under "
              f"'{a.trigger}', median of {a.repeats}")
        for k, v in med.items():
            print(f"  {k:24} {v:10.0f} steps/s")
        for k in ["single_over_eval_in_process", "vector_over_eval_in_process", "vector_over_eval_pool"]:
            print(f"  {k:28} {out[k]:.2f}")


if __name__ == "__main__":
    main()
