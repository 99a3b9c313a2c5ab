"""vfaug from Python: the cube-lifting task as a Gymnasium environment under vfaug's
re-placement protocol, the velocity field as an expert, and evaluation of any policy with the
numbers ``vfaug eval --json`` reports.

The physics, the episode draws, the re-placement and the success test are vfaug's own Rust code
(``vfaug._vfaug``): episode ``i`` of run seed ``s`` here is ``vfaug eval --seed s``'s episode
``i``, so a policy measured here is measured on the same episodes as vfaug's burn policies.

    import vfaug
    env = vfaug.CubeLiftEnv(perturbation="grasp")
    obs, info = env.reset(seed=0)          # vfaug eval's episode 0
    while True:
        action = env.expert_action()       # the velocity field's label for this state
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    print(info["success"], info["perturbed"], info["phase"])
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Iterable, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _vfaug
from ._vfaug import ACTION_DIM, LAYOUT_VERSION, OBS_DIM

__all__ = [
    "ACTION_DIM",
    "LAYOUT_VERSION",
    "OBS_DIM",
    "CubeLiftEnv",
    "CubeLiftVectorEnv",
    "evaluate",
    "observation_fields",
    "action_fields",
    "wilson",
]

#: The perturbations ``vfaug eval`` runs by default: the event triggers (the primary metric).
TRIGGERS = ("pre-grasp", "grasp", "closing")


def observation_fields() -> list[tuple[str, int, int]]:
    """The observation's named slices ``(name, offset, length)``, in order."""
    return _vfaug.layout()[0]


def action_fields() -> list[tuple[str, int, int]]:
    """The action's named slices ``(name, offset, length)``, in order."""
    return _vfaug.layout()[1]


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of k successes in n trials (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _spaces(action_high: Sequence[float]) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
    high = np.asarray(action_high, dtype=np.float32)
    return obs, spaces.Box(-high, high, dtype=np.float32)


def _info(raw: dict) -> dict:
    info = dict(raw)
    # Gymnasium wants plain values; fired_at is None until the re-placement.
    info["fired_at"] = -1 if info.get("fired_at") is None else int(info["fired_at"])
    return info


class CubeLiftEnv(gym.Env):
    """The task exactly as ``vfaug eval`` runs it, one episode at a time.

    Observation: 17 float32 (``observation_fields()``: end-effector position, yaw as cos/sin,
    gripper opening, cube position and quaternion, cube relative to the end effector, gripper
    target). Action: 5 float32 (``action_fields()``: translation per step, yaw per step,
    gripper command > 0 closes). 20 Hz control over vfaug's rapier3d physics.

    ``reset(seed=i)`` starts episode ``i`` of ``run_seed`` (default: the configuration's
    ``run.seed``, as ``vfaug eval``); ``reset()`` without a seed starts the next index. Options
    of ``reset``: ``perturbation`` (``"t=30"``, ``"pre-grasp"``, ``"grasp"``, ``"closing"`` or
    ``None``: when the cube is re-placed, as ``vfaug eval --perturb-steps/--triggers``),
    ``cube_distance`` and ``push`` (as the constructor's).

    Reward 1 on the step that lifts the cube; ``terminated`` on success, ``truncated`` at the
    horizon. ``info``: ``step``, ``success``, ``fired`` and ``fired_at`` (the re-placement's
    step, -1 before it), ``perturbed`` (re-placed before the grasp: the episodes ``vfaug eval``
    scores) and ``phase`` (of the demonstration the re-placement happened in).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        perturbation: Optional[str] = None,
        *,
        run_seed: Optional[int] = None,
        config: Optional[str] = None,
        cube_distance: Optional[float] = None,
        push: float = 0.0,
    ):
        super().__init__()
        self._args = dict(
            config=config,
            seed=run_seed,
            perturbation=perturbation,
            cube_distance=cube_distance,
            push=push,
        )
        self._core = _vfaug.Env(**self._args)
        self.observation_space, self.action_space = _spaces(self._core.action_high)
        self.horizon = self._core.horizon
        self._next_index = 0

    @property
    def perturbation(self) -> str:
        return self._core.perturbation

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if options:
            unknown = set(options) - {"perturbation", "cube_distance", "push"}
            if unknown:
                raise ValueError(
                    f"reset options {sorted(unknown)}: expected perturbation, cube_distance, push"
                )
            args = dict(self._args, **options)
            if args != self._args:
                self._core = _vfaug.Env(**args)
                self._args = args
        index = self._next_index if seed is None else int(seed)
        if index < 0:
            raise ValueError(f"seed {seed}: an episode index is a non-negative integer")
        self._next_index = index + 1
        obs = np.asarray(self._core.reset(index), dtype=np.float32)
        return obs, _info(self._core.info())

    def step(self, action):
        a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        obs, success, done = self._core.step(a)
        info = _info(self._core.info())
        return (
            np.asarray(obs, dtype=np.float32),
            1.0 if success else 0.0,
            bool(success),
            bool(done and not success),
            info,
        )

    def expert_action(self, kind: str = "field") -> np.ndarray:
        """The expert's action at the current state: ``"field"``, the velocity field around a
        demonstration planned for this episode's initial state (the labeller of vfaug's data,
        ``vfaug eval --model field``), or ``"scripted"`` (the scripted grasp)."""
        return np.asarray(self._core.expert_action(kind), dtype=np.float32)

    def outcome(self):
        """The episode's outcome, for ``cell``."""
        return self._core.outcome()


class CubeLiftVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of ``CubeLiftEnv`` stepped together in Rust threads without the GIL
    (``gymnasium.vector`` API, next-step autoreset: a finished environment's next action is
    ignored and it starts the next episode index).

    ``reset(seed=s)`` starts episodes ``s, s+1, ..., s+num_envs-1``; each later episode takes
    the next index not yet started."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        perturbation: Optional[str] = None,
        *,
        run_seed: Optional[int] = None,
        config: Optional[str] = None,
        threads: Optional[int] = None,
    ):
        self._core = _vfaug.VecEnv(num_envs, config, run_seed, perturbation, threads)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._core.action_high)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.horizon = self._core.horizon
        self._next_index = 0
        self._indices = np.zeros(num_envs, dtype=np.int64)
        self._done = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if options:
            raise ValueError("CubeLiftVectorEnv.reset takes no options: set them in the constructor")
        start = self._next_index if seed is None else int(seed)
        idx = list(range(start, start + self.num_envs))
        self._next_index = start + self.num_envs
        self._indices[:] = idx
        self._done[:] = False
        obs = np.asarray(self._core.reset(idx), dtype=np.float32)
        return obs, self._infos()

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, ACTION_DIM)
        restart = np.flatnonzero(self._done)
        obs, success, done = self._core.step(a)
        obs = np.asarray(obs, dtype=np.float32)
        if restart.size:
            idx = self._indices.tolist()
            for k in restart:
                idx[k] = self._next_index
                self._next_index += 1
            fresh = np.asarray(self._core.reset_some(restart.tolist(), [idx[k] for k in restart]))
            obs[restart] = fresh
            self._indices[:] = idx
        success = np.asarray(success, dtype=bool)
        done = np.asarray(done, dtype=bool)
        success[restart] = False
        done[restart] = False
        self._done = done
        rewards = success.astype(np.float64)
        return obs, rewards, success.copy(), done & ~success, self._infos()

    def _infos(self) -> dict:
        raw = [_info(d) for d in self._core.infos()]
        keys = raw[0].keys() if raw else []
        return {k: np.asarray([r[k] for r in raw]) for k in keys} | {"episode_index": self._indices.copy()}

    def expert_actions(self, kind: str = "field") -> np.ndarray:
        """Every environment's expert action (see ``CubeLiftEnv.expert_action``), ``[n, 5]``."""
        return np.asarray(self._core.expert_actions(kind), dtype=np.float32)


def cell(perturbation: str, outcomes: Iterable[Any], horizon: int) -> dict:
    """The ``vfaug eval --json`` cell (an entry of its ``steps``) of these episode outcomes."""
    return json.loads(_vfaug.cell_json(perturbation, list(outcomes), horizon))


Policy = Union[str, "os.PathLike[str]", Callable[[np.ndarray], np.ndarray]]


def evaluate(
    policy: Policy,
    perturbations: Sequence[str] = TRIGGERS,
    episodes: int = 100,
    *,
    run_seed: Optional[int] = None,
    config: Optional[str] = None,
    num_envs: int = 16,
    threads: Optional[int] = None,
) -> list[dict]:
    """Evaluates ``policy`` as ``vfaug eval`` does: ``episodes`` episodes under each
    perturbation, episode ``i`` being ``vfaug eval``'s episode ``i``. Returns one cell per
    perturbation with ``vfaug eval --json``'s fields (k/n over the really-perturbed episodes,
    the Wilson 95 % interval, phases, steps left).

    ``policy``: a callable from observations ``[n, 17]`` to actions ``[n, 5]`` (float32),
    ``"field"`` / ``"scripted"`` for vfaug's experts, or a checkpoint directory that ``vfaug
    train`` wrote (a ``str`` or ``os.PathLike`` holding ``policy.json``): its episodes run in
    Rust through ``vfaug eval --model DIR``'s code, on ``threads`` threads (default: the cores),
    and the cells are that command's. A callable with a ``reset(env_ids)`` method has it called
    with the environments that start a new episode, before it acts on them (for policies with a
    history or an action queue)."""
    if episodes < 1:
        raise ValueError(f"episodes {episodes}: expected at least 1")
    if isinstance(policy, os.PathLike) or (
        isinstance(policy, str) and policy not in ("field", "scripted")
    ):
        path = os.fspath(policy)
        if not os.path.isdir(path):
            raise ValueError(
                f"policy {path!r}: expected a checkpoint directory (vfaug train --out DIR), "
                '"field", "scripted" or a callable'
            )
        rows = _vfaug.evaluate_model(
            path, list(perturbations), episodes, config, run_seed, threads
        )
        return [json.loads(r) for r in rows]
    cells = []
    for pert in perturbations:
        n = min(num_envs, episodes)
        venv = _vfaug.VecEnv(n, config, run_seed, pert, threads)
        # The first n episodes start together; each environment that finishes takes the next
        # episode in order. The loop is in lockstep, so which environment runs which episode
        # depends on the episodes' lengths only, never on timing, and an episode's outcome on
        # its index only; no environment idles while episodes are left.
        first = list(range(n))
        pending = list(range(episodes - 1, n - 1, -1))
        obs = np.asarray(venv.reset(first), dtype=np.float32)
        running = np.ones(n, dtype=bool)
        if callable(getattr(policy, "reset", None)):
            policy.reset(list(range(n)))
        outcomes: dict[int, Any] = {}
        current = list(first)
        while running.any():
            if isinstance(policy, str):
                obs, _, done = venv.step_expert(policy)
            else:
                actions = np.ascontiguousarray(policy(obs), dtype=np.float32)
                if actions.shape != (n, ACTION_DIM):
                    raise ValueError(
                        f"the policy returned actions of shape {actions.shape}, expected {(n, ACTION_DIM)}"
                    )
                obs, _, done = venv.step(actions)
            obs = np.asarray(obs, dtype=np.float32)
            finished = [k for k in range(n) if running[k] and done[k]]
            if not finished:
                continue
            results = venv.outcomes()
            restart = []
            for k in finished:
                outcomes[current[k]] = results[k]
                if pending:
                    current[k] = pending.pop()
                    restart.append(k)
                else:
                    running[k] = False
            if restart:
                fresh = np.asarray(venv.reset_some(restart, [current[k] for k in restart]))
                obs[restart] = fresh
                if callable(getattr(policy, "reset", None)):
                    policy.reset(restart)
        c = cell(pert, [outcomes[i] for i in range(episodes)], venv.horizon)
        cells.append(c)
    return cells
