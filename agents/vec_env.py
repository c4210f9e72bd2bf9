"""An SB3 ``VecEnv`` over the native vector env (:class:`tbi_env.envs.vector.TrackMaintenanceVectorEnv`).

:class:`NativeVecEnv` gives SB3 the semantics of ``DummyVecEnv`` / ``SubprocVecEnv`` over
``Monitor(FixedScenarioCycle(gym.make(ENV_ID, **env_kwargs)))`` workers (what ``agents.ppo`` builds), while
every ``step`` solves the N passages with one ``tbi_env.simulate_batch`` call:

- auto-reset at ``done`` with ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``,
  the reset's info in ``reset_infos[i]``;
- ``seed(s)``: env ``i`` gets seed ``s + i`` at the next ``reset()`` (then fresh draws from its own
  ``np_random``), ``set_options`` likewise; same seeds, same trajectories as ``SubprocVecEnv``;
- optional per-env Monitor records identical to SB3's ``Monitor`` (``info["episode"]`` with ``r`` rounded
  to 6 digits, ``l``, ``t`` and the ``info_keywords``; one ``<path>.monitor.csv`` per env, the same names
  and columns as the per-worker Monitors), so ``evaluate_policy``, ``rollout/ep_*`` and the monitor CSVs
  read the same;
- optional fixed-scenario cycling per env (the ``FixedScenarioCycle`` of the evaluation envs).

:class:`VecActionTable` wraps any SB3 ``VecEnv`` of ``MultiDiscrete`` actions (this one,
:class:`agents.ray_vec_env.RayVecEnv`, ``DummyVecEnv``, ``SubprocVecEnv``) so that the learner acts in
``Discrete(k)`` over a table of ``k`` of the env's actions (``train.py --action-set``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from agents.evaluation import ENV_ID

__all__ = ["NativeVecEnv", "VecActionTable", "monitor_csv_start"]


def monitor_csv_start(path) -> float | None:
    """The ``t_start`` of an existing Monitor CSV ``<path>.monitor.csv`` (or ``path`` itself), else None.

    Used to append to a Monitor file (``train.py --resume``): SB3's ``Monitor(override_existing=False)``
    appends rows without a header, so it is used only where the file exists with a valid header line.
    """
    if path is None:
        return None
    p = Path(path)
    if not p.name.endswith("monitor.csv"):
        p = p.with_name(p.name + ".monitor.csv")
    if not p.is_file():
        return None
    with open(p, encoding="utf-8") as fh:
        first = fh.readline()
    try:
        start = float(json.loads(first[1:])["t_start"]) if first.startswith("#") else None
    except (ValueError, KeyError, TypeError):
        start = None
    return start


class _EpisodeRecorder:
    """What SB3's ``Monitor`` records for one env (same values, same CSV), without wrapping the env."""

    def __init__(self, filename: str | None, info_keywords: Sequence[str], env_id: str, append: bool = False):
        self.t_start = time.time()
        self.info_keywords = tuple(info_keywords)
        self.results_writer = None
        if filename is not None:
            start = monitor_csv_start(filename) if append else None
            if start is not None:  # continue the file: same t_start, rows appended, no second header
                self.t_start = start
            self.results_writer = ResultsWriter(
                filename,
                header={"t_start": self.t_start, "env_id": str(env_id)},
                extra_keys=self.info_keywords,
                override_existing=start is None,
            )
        self.rewards: list[float] = []
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self.episode_times: list[float] = []
        self.total_steps = 0

    def on_reset(self) -> None:
        self.rewards = []

    def on_step(self, reward: float, done: bool, info: dict[str, Any]) -> None:
        self.rewards.append(float(reward))
        if done:
            ep_rew = sum(self.rewards)
            ep_len = len(self.rewards)
            ep_info = {"r": round(ep_rew, 6), "l": ep_len, "t": round(time.time() - self.t_start, 6)}
            for key in self.info_keywords:
                ep_info[key] = info[key]
            self.episode_returns.append(ep_rew)
            self.episode_lengths.append(ep_len)
            self.episode_times.append(time.time() - self.t_start)
            if self.results_writer:
                self.results_writer.write_row(ep_info)
            info["episode"] = ep_info
        self.total_steps += 1

    def close(self) -> None:
        if self.results_writer is not None:
            self.results_writer.close()


def record_sb3_step(venv, i: int, result: tuple, reset: Callable[[], tuple]) -> None:
    """SB3's bookkeeping of env ``i``'s step ``result = (obs, reward, terminated, truncated, info)`` in
    ``venv``'s buffers (``buf_rews``, ``buf_dones``, ``buf_infos``, ``buf_obs``, ``reset_infos``, the
    Monitor-like ``_recorders``): ``info["TimeLimit.truncated"]`` and, when the episode ended,
    ``info["terminal_observation"]`` and the auto-reset, whose ``(obs, info)`` ``reset()`` gives (it also
    tells the recorder). Shared by :class:`NativeVecEnv` and :class:`agents.ray_vec_env.RayVecEnv`."""
    obs, reward, terminated, truncated, info = result
    venv.buf_rews[i] = reward
    done = bool(terminated or truncated)
    venv.buf_dones[i] = done
    if venv._recorders is not None:
        venv._recorders[i].on_step(reward, done, info)
    info["TimeLimit.truncated"] = bool(truncated and not terminated)
    if done:
        info["terminal_observation"] = obs
        obs, venv.reset_infos[i] = reset()
    venv.buf_infos[i] = info
    venv.buf_obs[i] = obs


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``n_envs`` ``tbi_env/TrackMaintenance-v0`` envs stepped by one batched solve.

    :param n_envs: number of envs (lanes of the batched solve).
    :param env_kwargs: keyword arguments of ``TrackMaintenanceEnv`` (the same for every env).
    :param n_threads: threads of the batched solve (``None``: all cores; the results do not depend on it).
    :param monitor: record Monitor-style episode stats (``info["episode"]``; ``env_is_wrapped(Monitor)``
        is then True, as for Monitor-wrapped workers).
    :param monitor_paths: one Monitor CSV path per env (``None`` entries or ``None``: no file), named as
        SB3's ``Monitor(filename=...)`` names them (``.monitor.csv`` appended).
    :param info_keywords: info keys recorded at the end of an episode (Monitor ``info_keywords``).
    :param monitor_append: append to existing Monitor CSVs (keeping their ``t_start``) instead of replacing
        them (``train.py --resume``).
    :param scenarios: ``None`` (resets draw train scenarios), or one list of scenario indices per env: every
        reset of env ``i`` (explicit or automatic) goes to the next scenario of its list, cycling
        (``agents.ppo.FixedScenarioCycle``: ``options`` given to ``reset`` win over the cycle's).
    :param split: split of ``scenarios`` (not ``"test"``).
    """

    def __init__(
        self,
        n_envs: int,
        *,
        env_kwargs: Mapping[str, Any] | None = None,
        n_threads: int | None = None,
        monitor: bool = True,
        monitor_paths: Sequence[str | None] | None = None,
        info_keywords: Sequence[str] = (),
        scenarios: Sequence[Sequence[int]] | None = None,
        split: str = "validation",
        monitor_append: bool = False,
    ):
        from gymnasium.vector import AutoresetMode

        import tbi_env  # noqa: F401  (registration)
        from tbi_env.envs.vector import TrackMaintenanceVectorEnv

        self.venv = TrackMaintenanceVectorEnv(
            n_envs, n_threads=n_threads, autoreset_mode=AutoresetMode.DISABLED, **dict(env_kwargs or {})
        )
        self.envs = self.venv.envs
        super().__init__(n_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self.render_mode = self.venv.render_mode
        if monitor_paths is not None and len(monitor_paths) != n_envs:
            raise ValueError(f"monitor_paths must hold {n_envs} entries, got {len(monitor_paths)}")
        self.monitor = bool(monitor)
        self._recorders = (
            [
                _EpisodeRecorder(
                    None if monitor_paths is None else monitor_paths[i], info_keywords, ENV_ID, monitor_append
                )
                for i in range(n_envs)
            ]
            if self.monitor
            else None
        )
        if scenarios is not None:
            scenarios = [[int(k) for k in s] for s in scenarios]
            if len(scenarios) != n_envs or any(not s for s in scenarios):
                raise ValueError(f"scenarios must hold {n_envs} non-empty lists of scenario indices")
            if split == "test":
                raise ValueError(
                    "split: the test scenarios are for the benchmark only, not for training-time evaluation"
                )
        self.scenarios = scenarios
        self.split = split
        self._next_scenario = [0] * n_envs
        self.actions: np.ndarray | None = None
        self.buf_obs = np.zeros((n_envs, *self.observation_space.shape), dtype=self.observation_space.dtype)
        self.buf_dones = np.zeros((n_envs,), dtype=bool)
        self.buf_rews = np.zeros((n_envs,), dtype=np.float32)
        self.buf_infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]

    # ---------------------------------------------------------------------------------- resets
    def _reset_env(self, i: int, seed: int | None = None, options: dict | None = None):
        if self.scenarios is not None:
            cyc = self.scenarios[i]
            k = cyc[self._next_scenario[i] % len(cyc)]
            self._next_scenario[i] += 1
            options = dict(options or {})
            options.setdefault("scenario", k)
            options.setdefault("split", self.split)
        if self._recorders is not None:
            self._recorders[i].on_reset()
        return self.venv.reset_sub_env(i, seed=seed, options=options)

    def reset(self):
        for i in range(self.num_envs):
            opts = self._options[i] if self._options[i] else None
            obs, self.reset_infos[i] = self._reset_env(i, seed=self._seeds[i], options=opts)
            self.buf_obs[i] = obs
        self._reset_seeds()
        self._reset_options()
        return np.copy(self.buf_obs)

    # ----------------------------------------------------------------------------------- steps
    def step_async(self, actions: np.ndarray) -> None:
        self.actions = actions

    def step_wait(self):
        if self.actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        actions = [self.actions[i] for i in range(self.num_envs)]
        self.actions = None
        # each env's bookkeeping and reset run in step_sub_envs's per-sub-env callback, in env order
        self.venv.step_sub_envs(actions, after=self._after_step)
        obs_out, rews, dones = np.copy(self.buf_obs), np.copy(self.buf_rews), np.copy(self.buf_dones)
        return obs_out, rews, dones, deepcopy(self.buf_infos)

    def _after_step(self, i: int, result: tuple) -> None:
        """Record env ``i``'s step, reset it if it is done (SB3's auto-reset)."""
        record_sb3_step(self, i, result, lambda: self._reset_env(i))

    # ------------------------------------------------------------------------------ the rest
    def close(self) -> None:
        if self._recorders is not None:
            for r in self._recorders:
                r.close()
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [env.render() for env in self.envs]

    def _targets(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: int | Iterable[int] | None = None) -> list[Any]:
        return [self.envs[i].get_wrapper_attr(attr_name) for i in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: int | Iterable[int] | None = None) -> None:
        for i in self._targets(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: int | Iterable[int] | None = None, **method_kwargs
    ) -> list[Any]:
        return [
            self.envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs)
            for i in self._targets(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: int | Iterable[int] | None = None) -> list[bool]:
        """True where the env is an instance of ``wrapper_class``, or it is ``Monitor`` and stats are recorded
        (the adapter records exactly what a ``Monitor`` wrapper would)."""
        monitored = self.monitor and issubclass(Monitor, wrapper_class)
        return [monitored or isinstance(self.envs[i], wrapper_class) for i in self._targets(indices)]

    # Monitor-like accessors (per env)
    def get_episode_rewards(self) -> list[list[float]]:
        return [] if self._recorders is None else [list(r.episode_returns) for r in self._recorders]

    def get_episode_lengths(self) -> list[list[int]]:
        return [] if self._recorders is None else [list(r.episode_lengths) for r in self._recorders]


class VecActionTable(VecEnvWrapper):
    """The learner acts in ``Discrete(k)``; action ``i`` of env ``j`` steps it with the row ``i`` of a table.

    Wraps any SB3 ``VecEnv`` with a ``MultiDiscrete`` action space (:class:`NativeVecEnv`,
    :class:`agents.ray_vec_env.RayVecEnv`, ``DummyVecEnv``, ``SubprocVecEnv``): ``step_async`` maps the
    batch of ``n_envs`` indices to the ``(n_envs, n_bands)`` actions of the table and steps the wrapped
    env with them; observations, rewards, dones and infos are the wrapped env's (``info["action"]`` is the
    applied ``MultiDiscrete`` action). Everything else (seeds, Monitor records, attributes) is forwarded.

    Parameters
    ----------
    venv : VecEnv
        The wrapped vector env (``MultiDiscrete`` actions).
    action_set : agents.action_set.ActionSet
        The table: ``k`` distinct actions of the wrapped env's action space.
    """

    def __init__(self, venv: VecEnv, action_set):
        space = venv.action_space
        if not isinstance(space, spaces.MultiDiscrete):
            raise TypeError(
                "VecActionTable needs a vec env with a MultiDiscrete action space, got "
                f"{type(space).__name__}"
            )
        nvec = tuple(int(x) for x in np.asarray(space.nvec).reshape(-1))
        if tuple(action_set.nvec) != nvec:
            raise ValueError(
                f"action_set: the actions are for MultiDiscrete({list(action_set.nvec)}), the env's are "
                f"MultiDiscrete({list(nvec)})"
            )
        super().__init__(venv, action_space=spaces.Discrete(action_set.k))
        self.action_set = action_set
        self._dtype = space.dtype

    def step_async(self, actions: np.ndarray) -> None:
        idx = np.asarray(actions).reshape(-1)
        if idx.shape != (self.num_envs,):
            raise ValueError(
                f"actions must hold one index per env ({self.num_envs}), got shape {np.shape(actions)}"
            )
        self.venv.step_async(self.action_set.lookup(idx).astype(self._dtype, copy=False))

    def step_wait(self):
        return self.venv.step_wait()

    def reset(self):
        return self.venv.reset()
