"""The Python package against the `vfaug` binary: the environment is `vfaug eval`'s task episode
for episode, and `vfaug.evaluate` reports what `vfaug eval --json` reports."""

import json
import os
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vfaug

ROOT = Path(__file__).resolve().parents[2]
VFAUG = os.environ.get("VFAUG_BIN", str(ROOT / "target" / "debug" / "vfaug"))
RUN_SEED = 3


def vfaug_eval(model, steps, triggers, episodes, seed=RUN_SEED):
    """`vfaug eval --json --per-episode`'s cells, in-process (no pool needed for a check)."""
    args = [VFAUG, "eval", "--model", model, "--episodes", str(episodes), "--seed", str(seed),
            "--json", "--per-episode", "--quiet", "--in-process"]
    args += ["--perturb-steps"] + ([",".join(str(s) for s in steps)] if steps else [])
    args += ["--triggers"] + ([",".join(triggers)] if triggers else [])
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    # The table first, the JSON summary on the last line.
    return json.loads(out.strip().splitlines()[-1])["steps"]


def run_expert(env, index, kind, perturbation):
    obs, info = env.reset(seed=index, options={"perturbation": perturbation})
    while True:
        obs, reward, terminated, truncated, info = env.step(env.expert_action(kind))
        if terminated or truncated:
            return info


def test_check_env_passes():
    env = vfaug.CubeLiftEnv("grasp", run_seed=RUN_SEED)
    check_env(env, skip_render_check=True)
    env = vfaug.CubeLiftEnv(None)
    check_env(env, skip_render_check=True)


def test_layouts_are_named_and_match_the_spaces():
    obs = vfaug.observation_fields()
    act = vfaug.action_fields()
    assert [n for n, _, _ in obs][:3] == ["ee_pos", "ee_yaw_cos_sin", "gripper_opening"]
    assert sum(l for _, _, l in obs) == vfaug.OBS_DIM == 17
    assert [n for n, _, _ in act] == ["delta_pos", "delta_yaw", "grip"]
    env = vfaug.CubeLiftEnv()
    assert env.observation_space.shape == (vfaug.OBS_DIM,)
    assert env.action_space.shape == (vfaug.ACTION_DIM,)


@pytest.mark.parametrize("model", ["scripted", "field"])
def test_an_expert_through_the_env_succeeds_exactly_where_vfaug_eval_does(model):
    episodes = 6 if model == "field" else 10
    cells = vfaug_eval(model, [30], ["pre-grasp", "grasp", "closing"], episodes)
    env = vfaug.CubeLiftEnv(run_seed=RUN_SEED)
    perturbed = 0
    for cell in cells:
        assert len(cell["per_episode"]) == episodes
        for ep in cell["per_episode"]:
            info = run_expert(env, ep["index"], model, cell["trigger"])
            got = (info["success"], info["perturbed"], info["phase"], info["step"])
            want = (ep["success"], ep["perturbed"], ep["phase"], ep["steps"])
            assert got == want, f"{model} {cell['trigger']} episode {ep['index']}"
            want_fired = -1 if ep["fired_at"] is None else ep["fired_at"]
            assert info["fired_at"] == want_fired
            perturbed += ep["perturbed"]
    # The comparison covers really-perturbed episodes, not only ones the cube was never moved.
    assert perturbed > 0


def test_evaluate_with_an_expert_equals_vfaug_eval_json():
    cells = vfaug_eval("scripted", [30], ["grasp", "closing"], 12)
    ours = vfaug.evaluate("scripted", ["t=30", "grasp", "closing"], 12, run_seed=RUN_SEED,
                          num_envs=5)
    for want, got in zip(cells, ours):
        want = {k: v for k, v in want.items() if k != "per_episode"}
        assert got == want


def test_evaluate_a_checkpoint_directory_equals_vfaug_eval_json(tmp_path):
    """A `vfaug train` checkpoint scored from Python: the cells `vfaug eval --model DIR` prints,
    whatever the thread count."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[dataset]\ndemos = 3\nrollouts = 0\n")
    data, model = tmp_path / "data", tmp_path / "mlp"
    subprocess.run([VFAUG, "generate", "--variant", "wo-aug", "--config", str(cfg), "--out",
                    str(data), "--in-process", "--quiet"], check=True, capture_output=True)
    subprocess.run([VFAUG, "train", "--dataset", str(data / "dataset.mcap"), "--policy", "mlp",
                    "--steps", "30", "--out", str(model), "--quiet"], check=True,
                   capture_output=True)
    cells = vfaug_eval(str(model), [30], ["grasp"], 6)
    for threads in (1, 3):
        ours = vfaug.evaluate(model, ["t=30", "grasp"], 6, run_seed=RUN_SEED, threads=threads)
        assert len(ours) == len(cells) == 2
        for want, got in zip(cells, ours):
            want = {k: v for k, v in want.items() if k != "per_episode"}
            assert got == want
    with pytest.raises(ValueError, match="checkpoint directory"):
        vfaug.evaluate(str(tmp_path / "absent"), ["grasp"], 2)


class NumpyGrasp:
    """A policy that sees only the observation: align over the cube, descend, close, lift.
    Deliberately plain; the test needs a callable that sometimes succeeds and sometimes not."""

    def __init__(self):
        self.resets = 0

    def reset(self, env_ids):
        self.resets += len(env_ids)

    def __call__(self, obs):
        rel = obs[:, 13:16]
        opening = obs[:, 5]
        target = obs[:, 16]
        a = np.zeros((obs.shape[0], vfaug.ACTION_DIM), dtype=np.float32)
        for k in range(obs.shape[0]):
            dx, dy, dz = rel[k]
            closing = target[k] < 0.5 * max(opening.max(), 1e-3) or opening[k] < 0.02
            if np.hypot(dx, dy) > 0.006 and not closing:
                a[k, :2] = np.clip([dx, dy], -0.01, 0.01)
                a[k, 2] = 0.01 if dz < -0.05 else 0.0
                a[k, 4] = -1.0
            elif dz < -0.005 and not closing:
                a[k, 2] = max(dz, -0.01)
                a[k, 4] = -1.0
            else:
                a[k, 4] = 1.0
                a[k, 2] = 0.01 if opening[k] < 0.06 else 0.0
        return a


def test_evaluate_a_python_callable_reports_vfaug_eval_fields():
    episodes = 8
    policy = NumpyGrasp()
    cells = vfaug.evaluate(policy, ["pre-grasp", "grasp", "closing"], episodes,
                           run_seed=RUN_SEED, num_envs=3)
    assert policy.resets == 3 * episodes
    reference = vfaug_eval("scripted", [], ["grasp"], 2)[0]
    env = vfaug.CubeLiftEnv(run_seed=RUN_SEED)
    for cell in cells:
        assert set(cell) == set(reference) - {"per_episode"}
        # The same episodes stepped one by one through the Gymnasium env, an independent path.
        k = n = kp = np_ = 0
        for i in range(episodes):
            obs, info = env.reset(seed=i, options={"perturbation": cell["trigger"]})
            while True:
                obs, _, term, trunc, info = env.step(policy(obs[None, :])[0])
                if term or trunc:
                    break
            n += 1
            k += info["success"]
            np_ += info["perturbed"]
            kp += info["success"] and info["perturbed"]
        assert (cell["episodes"], cell["successes"]) == (n, k)
        assert (cell["perturbed_episodes"], cell["perturbed_successes"]) == (np_, kp)
        lo, hi = vfaug.wilson(kp, np_)
        assert cell["perturbed_ci_low"] == pytest.approx(lo, abs=1e-9)
        assert cell["perturbed_ci_high"] == pytest.approx(hi, abs=1e-9)


def test_vector_env_matches_single_envs_and_autoresets():
    n = 3
    venv = vfaug.CubeLiftVectorEnv(n, "grasp", run_seed=RUN_SEED, threads=2)
    assert isinstance(venv, gym.vector.VectorEnv)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (n, vfaug.OBS_DIM) and obs.dtype == np.float32
    assert infos["episode_index"].tolist() == [0, 1, 2]
    single = vfaug.CubeLiftEnv("grasp", run_seed=RUN_SEED)
    want = [run_expert(single, i, "scripted", "grasp") for i in range(n)]
    finished = {}
    # Until episodes 0..n-1 have all ended: an autoreset episode (index n, …) can end before a
    # slower first one does.
    for _ in range(2 * venv.horizon + 2):
        obs, rew, term, trunc, infos = venv.step(venv.expert_actions("scripted"))
        for k in np.flatnonzero(term | trunc):
            i = int(infos["episode_index"][k])
            finished.setdefault(i, (bool(infos["success"][k]), int(infos["step"][k])))
        if all(i in finished for i in range(n)):
            break
    for i in range(n):
        assert finished[i] == (want[i]["success"], want[i]["step"])
    # Next-step autoreset: a finished environment starts the next unstarted index.
    obs, rew, term, trunc, infos = venv.step(np.zeros((n, vfaug.ACTION_DIM), np.float32))
    assert max(infos["episode_index"]) >= n


def test_bad_input_names_what_was_expected():
    with pytest.raises(ValueError, match="pre-grasp"):
        vfaug.CubeLiftEnv("sideways")
    env = vfaug.CubeLiftEnv()
    with pytest.raises(ValueError, match="reset"):
        env.step(np.zeros(5, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="5 floats"):
        env.step(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="field"):
        env.expert_action("oracle")
    with pytest.raises(ValueError, match="options"):
        env.reset(seed=0, options={"colour": "red"})
    with pytest.raises(ValueError, match="config"):
        vfaug.CubeLiftEnv(config="/nonexistent/vfaug.toml")
