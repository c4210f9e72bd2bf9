"""The native vector env of ``tbi_env/TrackMaintenance-v0`` (see :class:`TrackMaintenanceVectorEnv`)."""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate

from tbi_env._threads import limited_threads
from tbi_env.envs.track_maintenance import SOLVER_ERRORS, TrackMaintenanceEnv


class TrackMaintenanceVectorEnv(VectorEnv):
    r"""## Description

    `num_envs` copies of `TrackMaintenanceEnv` (`tbi_env/TrackMaintenance-v0`, same keyword arguments) stepped
    together: `step(actions)` prepares the N passages (decodes and checks every action, treats every track),
    runs them with **one** `tbi_env.simulate_batch(...)` call (the batched solver: one lane per passage,
    spread over `n_threads` threads) and finishes every sub-env's step (reward, info, track advance,
    observation). Per sub-env it gives exactly what the scalar env gives (observations, rewards,
    terminated/truncated and infos bit for bit, `gym.make_vec(..., vectorization_mode="sync")` with the same
    seeds included): every sub-env keeps its own random streams and the batched solver's per-passage results
    do not depend on the batch or on `n_threads`.

    Made by `gym.make_vec("tbi_env/TrackMaintenance-v0", num_envs=N, vectorization_mode="vector_entry_point",
    **kwargs)` or directly `TrackMaintenanceVectorEnv(N, **kwargs)`. The sub-envs are in `envs` (unwrapped).

    ## Action Space

    `single_action_space` = the scalar env's `MultiDiscrete([k] * n_bands)`, `k` = the maintenance model's
    methods + 1 (by default `k = 3`: 0 leave, 1 grind, 2 tamp per band); `action_space` =
    `batch_space(single_action_space, N)`, an integer `Box(0, k - 1, (N, n_bands))` (as for `SyncVectorEnv`).
    Invalid actions raise `ValueError` before any sub-env changed (the step is atomic).

    ## Observation Space

    `single_observation_space` = the scalar env's flat float32 `Box` (band RMS / nominal, speed / 400 km/h,
    and in the sequential mode the years since treatment and the passages left); `observation_space` =
    `batch_space(...)`, a `Box` of shape `(N, n_obs)`.

    ## Rewards, infos

    `rewards` is a float64 array of the sub-envs' rewards. `infos` is a dict of arrays with `_key` masks
    (`VectorEnv._add_info`, as `SyncVectorEnv`): every key of the scalar env's info, nested dicts (`cost`,
    `summary`, `scenario`) as nested dicts of arrays. A solver failure in one lane (divergence, non-finite
    output) ends that sub-env's episode only (`info["solver_failed"][i]`, the divergence penalty); the other
    lanes are unaffected and `step` never raises for it.

    ## Autoreset

    `metadata["autoreset_mode"]` is `autoreset_mode` (default `AutoresetMode.NEXT_STEP`, SyncVectorEnv's
    default): a sub-env that terminated or truncated is reset (without seed, from its own `np_random`)
    by the **next** `step`, whose action for it is ignored; that step returns its first observation, reward
    0, `terminated = truncated = False` and the reset info. `SAME_STEP` resets in the same step and puts
    the last observation and info in `infos["final_obs"]` / `infos["final_info"]`; `DISABLED` leaves the
    resets to the caller (`reset(options={"reset_mask": mask})`). All three behave as in `SyncVectorEnv`.

    ## Starting State

    `reset(seed=None | int | list, options=None)` resets every sub-env like `SyncVectorEnv`: an int seed
    `s` gives sub-env `i` the seed `s + i`, a list one seed per sub-env, `None` fresh entropy; `options`
    (the scalar env's `{"scenario": k, "split": ...}`) go to every sub-env; `options["reset_mask"]`
    (bool array of shape `(N,)`) resets only the masked sub-envs.

    ## Episode End

    As the scalar env (`passages` passages or a solver failure terminate; truncation only with
    `max_episode_steps`, counted per sub-env like `gymnasium.wrappers.TimeLimit`).

    ## Arguments

    - `num_envs` (default `1`): number of sub-envs (lanes of the batched solve).
    - `n_threads` (default `None`): threads of the batched solve (`tbi_env.simulate_batch(n_threads=...)`);
      `None`: all cores. The results do not depend on it (bit for bit).
    - `autoreset_mode` (default `AutoresetMode.NEXT_STEP`): `NEXT_STEP`, `SAME_STEP` or `DISABLED` (or
      their strings).
    - `max_episode_steps` (default `None`): truncate an episode after this many steps [steps, per sub-env];
      `None`: never.
    - `**env_kwargs`: the keyword arguments of `TrackMaintenanceEnv` with their units (`model`, `bands` [m],
      `speed_range_kmh` [km/h], `passages`, `dt` [s], ...), the same for every sub-env.

    The scalar env's `max_threads` (default 1) limits the BLAS pools during the batched solve; numba's
    threads are the batch's own (`n_threads`).

    ## Version History

    - v0: initial release (same sub-env as `tbi_env/TrackMaintenance-v0`, scenario-set version 2).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array", "ansi"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        n_threads: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        super().__init__()
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if n_threads is not None and (
            isinstance(n_threads, bool) or not isinstance(n_threads, (int, np.integer)) or n_threads < 1
        ):
            raise ValueError(f"n_threads must be None or an integer >= 1, got {n_threads!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        self.autoreset_mode = (
            autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        )
        self.n_threads = None if n_threads is None else int(n_threads)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.env_kwargs = dict(env_kwargs)

        first = TrackMaintenanceEnv(**copy.deepcopy(env_kwargs))  # checks every argument
        first.check_copies_memory(int(num_envs))  # before the other copies are made
        self.envs: list[TrackMaintenanceEnv] = [first] + [
            TrackMaintenanceEnv(**copy.deepcopy(env_kwargs)) for _ in range(int(num_envs) - 1)
        ]
        self.num_envs = len(self.envs)
        self.metadata = dict(self.envs[0].metadata)
        self.metadata["autoreset_mode"] = self.autoreset_mode
        self.render_mode = self.envs[0].render_mode
        self.single_action_space = self.envs[0].action_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = self.envs[0].observation_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        n = self.num_envs
        self._env_obs: list[Any] = [None] * n
        self._observations: Any = create_empty_array(self.single_observation_space, n=n, fn=np.zeros)
        self._rewards = np.zeros((n,), dtype=np.float64)
        self._terminations = np.zeros((n,), dtype=np.bool_)
        self._truncations = np.zeros((n,), dtype=np.bool_)
        self._autoreset_envs = np.zeros((n,), dtype=np.bool_)
        self._elapsed = np.zeros((n,), dtype=np.int64)

    # ------------------------------------------------------------------------------- properties
    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]  # per sub-env, as SyncVectorEnv
        """The np random seeds of the sub-envs."""
        return self.get_attr("np_random_seed")

    @property  # type: ignore[misc]  # read-only here, as SyncVectorEnv's
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """The numpy random generators of the sub-envs."""
        return self.get_attr("np_random")

    # --------------------------------------------------------------------------- sub-env level
    def reset_sub_env(
        self, index: int, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset sub-env ``index`` alone; return its ``(obs, info)`` (none of ``step``'s autoreset flags)."""
        obs, info = self.envs[index].reset(seed=seed, options=options)
        self._elapsed[index] = 0
        return obs, info

    def step_sub_envs(
        self,
        actions: Sequence[Any],
        indices: Sequence[int] | None = None,
        after: Callable[[int, tuple[Any, float, bool, bool, dict[str, Any]]], Any] | None = None,
    ) -> list[tuple[np.ndarray, float, bool, bool, dict[str, Any]]]:
        """Step sub-envs ``indices`` (default: all) with ``actions`` (one per index) in one batched solve.

        Returns each sub-env's ``step`` 5-tuple ``(obs, reward, terminated, truncated, info)``, exactly
        what the scalar env's ``step`` returns, in the order of ``indices``; no autoreset. Every action is
        checked before any sub-env changes (``ValueError`` / ``RuntimeError`` as the scalar ``step``).
        ``after(i, result)``, if given, is called for each sub-env once its result is final, in the order
        of ``indices`` (the SB3 adapter records and resets sub-env ``i`` there).
        """
        idx = list(range(self.num_envs)) if indices is None else [int(i) for i in indices]
        if len(actions) != len(idx):
            raise ValueError(f"got {len(actions)} actions for {len(idx)} sub-envs")
        if not idx:
            return []
        pending = [self.envs[i]._prepare_step(a) for i, a in zip(idx, actions, strict=True)]
        outcomes = self._solve(pending)
        out = []
        for i, p, outcome in zip(idx, pending, outcomes, strict=True):
            out.append(self._finish_sub_env(i, p, outcome))
            if after is not None:
                after(i, out[-1])
        return out

    def _finish_sub_env(self, i: int, pending: Any, outcome: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.envs[i]._finish_step(pending, outcome)
        self._elapsed[i] += 1
        if self.max_episode_steps is not None and self._elapsed[i] >= self.max_episode_steps:
            truncated = True
        return obs, reward, terminated, truncated, info

    def _solve(self, pending: Sequence[Any]) -> list[tuple[Any, dict[str, Any] | None, str]]:
        """One ``tbi_env.simulate_batch`` call for the prepared passages; one outcome per passage."""
        import tbi_env

        passages = [{"irregularity": p.profile, **p.passage_kwargs} for p in pending]
        common: dict[str, Any] = {}
        model = passages[0].get("model")
        if all(p.get("model") is model or p.get("model") == model for p in passages):
            common["model"] = model  # one shared model: one group of lanes in the batched backend
            for p in passages:
                p.pop("model", None)
        # only the BLAS pools: numba's own threads are the batch's
        with limited_threads(self.envs[0]._max_threads, user_api="blas"):
            try:
                results = tbi_env.simulate_batch(
                    passages, n_threads=self.n_threads, errors="return", **common
                )
            except SOLVER_ERRORS:
                # a failure the batch raised instead of returning: solve lane by lane, so that only the
                # failing passage fails (its exception becomes its outcome)
                results = []
                for p in passages:
                    try:
                        (r,) = tbi_env.simulate_batch(
                            [p], n_threads=self.n_threads, errors="return", **common
                        )
                    except SOLVER_ERRORS as exc:
                        r = exc
                    results.append(r)
            if len(results) != len(passages):
                raise RuntimeError(
                    f"simulate_batch returned {len(results)} results for {len(passages)} passages"
                )
            return [TrackMaintenanceEnv._passage_outcome(r) for r in results]

    # --------------------------------------------------------------------------------- gym API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the sub-envs (all, or ``options["reset_mask"]``) exactly as ``SyncVectorEnv.reset`` does."""
        if seed is None:
            seed = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seed = [int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, (bool, np.bool_, str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
            raise TypeError(
                "seed must be None, an integer >= 0 or a sequence of num_envs integers/None, "
                f"got {seed!r} ({type(seed).__name__})"
            )
        seed = list(seed)
        if len(seed) != self.num_envs:
            raise ValueError(
                f"If seeds are passed as a list the length must match num_envs={self.num_envs} "
                f"but got length={len(seed)}."
            )
        options = None if options is None else dict(options)
        if options is not None and "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
            if mask.shape != (self.num_envs,):
                raise ValueError(
                    f"`options['reset_mask']` must have shape `({self.num_envs},)`, got {mask.shape}"
                )
            if mask.dtype != np.bool_:
                raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
            if not np.any(mask):
                raise ValueError(
                    "`options['reset_mask']` must contain a boolean array with at least one True value, "
                    f"got {mask}"
                )
        else:
            mask = np.ones((self.num_envs,), dtype=np.bool_)
        self._terminations[mask] = False
        self._truncations[mask] = False
        self._autoreset_envs[mask] = False
        infos: dict[str, Any] = {}
        for i in range(self.num_envs):
            if mask[i]:
                self._env_obs[i], env_info = self.reset_sub_env(i, seed=seed[i], options=options)
                infos = self._add_info(infos, env_info, i)
        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        return copy.deepcopy(self._observations), infos

    def step(self, actions: Any):
        """Step every sub-env (autoresetting the done ones per ``autoreset_mode``) with one batched solve."""
        if any(o is None for o in self._env_obs):
            raise RuntimeError("call reset() before step()")
        acts = list(iterate(self.action_space, actions))
        if len(acts) != self.num_envs:
            raise ValueError(f"actions must hold {self.num_envs} actions, got {len(acts)}")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and np.any(self._autoreset_envs):
            raise RuntimeError(
                f"sub-env(s) {np.flatnonzero(self._autoreset_envs).tolist()} ended; with autoreset_mode "
                "DISABLED reset them first (reset(options={'reset_mask': mask}))"
            )
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
            raise ValueError(f"Unexpected autoreset mode, {mode}")
        auto = mode == AutoresetMode.NEXT_STEP
        stepped = [i for i in range(self.num_envs) if not (auto and self._autoreset_envs[i])]
        results = dict(zip(stepped, self.step_sub_envs([acts[i] for i in stepped], stepped), strict=True))

        infos: dict[str, Any] = {}
        for i in range(self.num_envs):
            if i not in results:  # NEXT_STEP autoreset: this step is the reset
                self._env_obs[i], env_info = self.reset_sub_env(i)
                self._rewards[i] = 0.0
                self._terminations[i] = False
                self._truncations[i] = False
            else:
                obs, r, term, trunc, env_info = results[i]
                self._env_obs[i], self._rewards[i], self._terminations[i], self._truncations[i] = (
                    obs,
                    r,
                    term,
                    trunc,
                )
                if mode == AutoresetMode.SAME_STEP and (term or trunc):
                    infos = self._add_info(infos, {"final_obs": obs, "final_info": env_info}, i)
                    self._env_obs[i], env_info = self.reset_sub_env(i)
            infos = self._add_info(infos, env_info, i)

        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            copy.deepcopy(self._observations),
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            infos,
        )

    def render(self) -> tuple[Any, ...]:
        """The sub-envs' renders (``render_mode`` of the sub-envs), one per sub-env."""
        return tuple(env.render() for env in self.envs)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call method ``name`` of every sub-env (or get the attribute if it is not callable)."""
        out = []
        for env in self.envs:
            f = env.get_wrapper_attr(name)
            out.append(f(*args, **kwargs) if callable(f) else f)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every sub-env."""
        return self.call(name)

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | Any) -> None:
        """Set attribute ``name`` of the sub-envs (a list / tuple: one value per sub-env)."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                "Values must be a list or tuple with length equal to the number of environments. "
                f"Got `{len(values)}` values for {self.num_envs} environments."
            )
        for env, v in zip(self.envs, values, strict=True):
            env.set_wrapper_attr(name, v)

    def close_extras(self, **kwargs: Any) -> None:
        for env in getattr(self, "envs", []):
            env.close()

    def __repr__(self) -> str:
        return f"TrackMaintenanceVectorEnv(num_envs={self.num_envs}, n_threads={self.n_threads})"


__all__ = ["TrackMaintenanceVectorEnv"]
