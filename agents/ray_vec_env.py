"""An SB3 ``VecEnv`` whose sub-envs live in Ray actors across a cluster (``train.py --ray``).

:class:`RayVecEnv` spreads ``n_envs`` sub-envs of ``tbi_env/TrackMaintenance-v0`` over ``n_workers`` Ray
actors: actor ``w`` holds one contiguous block of them as **one** native vector env
(:class:`tbi_env.envs.vector.TrackMaintenanceVectorEnv`, one batched solve of the block's passages per
step). ``step_async`` sends every block its actions at once, ``step_wait`` gathers the blocks' results;
the learner (stable-baselines3's PPO) runs in the driver process as with a local vec env.

It gives SB3 exactly what :class:`agents.vec_env.NativeVecEnv` gives for the same seeds and the same number
of sub-envs — observations, rewards, dones and infos bit for bit, however the sub-envs are spread over the
actors (the batched solver's per-passage results do not depend on the batch):

- auto-reset at ``done`` on the actor, with ``infos[i]["terminal_observation"]`` and
  ``infos[i]["TimeLimit.truncated"]``, the reset's info in ``reset_infos[i]``;
- ``seed(s)``: sub-env ``i`` gets seed ``s + i`` at the next ``reset()``, ``set_options`` likewise;
- Monitor records (``info["episode"]`` with ``r`` rounded to 6 digits, ``l``, ``t`` and the
  ``info_keywords``; one ``<path>.monitor.csv`` per sub-env) are kept **in the driver** from the actors'
  float64 rewards, so the CSVs are written where the run's ``--out`` is, with the driver's clock (``t``,
  seconds since the Monitor started, is a wall time and differs between any two runs);
- optional fixed-scenario cycling per sub-env (the evaluation envs' ``FixedScenarioCycle``);
- ``env_method`` / ``get_attr`` / ``set_attr`` / ``env_is_wrapped`` / ``get_images`` act on the sub-envs
  in their actors (values travel by pickle).

Ray is the optional extra ``tbi-env[ray]``; without it this module imports, and making a
:class:`RayVecEnv` raises an ``ImportError`` naming ``pip install 'tbi-env[ray]'``.

An actor that dies (its node is lost) takes its sub-envs' episode state with it: the next ``step_wait``
raises ``RuntimeError`` naming the sub-envs; continue from the run's last checkpoint (``train.py --resume``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from copy import deepcopy
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from agents.evaluation import ENV_ID
from agents.vec_env import _EpisodeRecorder, record_sb3_step

__all__ = ["RAY_INSTALL_HINT", "RayVecEnv", "block_bounds", "connect_ray", "import_ray"]

#: how to get Ray (the optional extra)
RAY_INSTALL_HINT = "pip install 'tbi-env[ray]'"

#: the most actors of one RayVecEnv (one per sub-env at most)
MAX_WORKERS = 256


def import_ray():
    """The ``ray`` module, or ``ImportError`` naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise ImportError(f"Ray is not installed; install it with {RAY_INSTALL_HINT}") from None
    return ray


def connect_ray(address: str | None = None, *, num_cpus: int | None = None):
    """Connect this process to a Ray cluster (once) and return the ``ray`` module.

    Parameters
    ----------
    address : str or None
        ``None`` / ``""`` / ``"local"``: start a local cluster on this machine (all its cores), unless this
        process is already connected; ``"auto"``: the cluster started on this machine with
        ``ray start --head``; ``"host:port"`` (GCS address of the head node) or ``"ray://host:10001"``
        (Ray client). Already connected: the existing connection is used whatever ``address`` is.
    num_cpus : int or None
        CPUs of a local cluster (``None``: this machine's cores); ignored for an existing cluster.
    """
    if address is not None and not isinstance(address, str):
        raise TypeError(f"address must be None or a str such as 'auto' or 'host:6379', got {address!r}")
    ray = import_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": "WARNING"}
    if address not in (None, "", "local"):
        kwargs["address"] = address
    else:  # a new local cluster, even where one started with 'ray start' runs on this machine
        kwargs["address"] = "local"
        if num_cpus is not None:
            kwargs["num_cpus"] = int(num_cpus)
    try:
        ray.init(**kwargs)
    except ConnectionError as exc:
        raise ConnectionError(
            f"cannot connect to the Ray cluster at {address!r} ({exc}); start one with 'ray start --head' "
            "or give its address as host:port"
        ) from None
    return ray


def block_bounds(n_envs: int, n_workers: int) -> list[tuple[int, int]]:
    """The ``[start, stop)`` sub-env ranges of the ``n_workers`` actors (contiguous, sizes differ by <= 1).

    The first ``n_envs % n_workers`` actors hold one sub-env more, as ``numpy.array_split`` shares.
    """
    for name, v, hi in (("n_envs", n_envs, None), ("n_workers", n_workers, n_envs)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, np.integer))
            or v < 1
            or (hi is not None and v > hi)
        ):
            rng = ">= 1" if hi is None else f"in 1..{hi} (n_envs)"
            raise ValueError(f"{name} must be an integer {rng}, got {v!r}")
    base, extra = divmod(int(n_envs), int(n_workers))
    out, start = [], 0
    for w in range(int(n_workers)):
        stop = start + base + (1 if w < extra else 0)
        out.append((start, stop))
        start = stop
    return out


class _SubEnvBlock:
    """What one Ray actor holds: a block of sub-envs as one native vector env (no Monitor, no buffers).

    ``reset`` / ``step`` return per sub-env what :class:`agents.vec_env.NativeVecEnv` computes before its
    Monitor records and buffers: the step 5-tuples with the raw float64 rewards and, for a finished
    sub-env, the ``(obs, info)`` of its automatic reset (the next fixed scenario where it cycles them).
    """

    def __init__(
        self,
        n: int,
        env_kwargs: Mapping[str, Any],
        n_threads: int,
        scenarios: Sequence[Sequence[int]] | None,
        split: str,
    ):
        from gymnasium.vector import AutoresetMode

        from tbi_env._threads import set_thread_env

        set_thread_env(n_threads, override=True)  # BLAS / OpenMP pools of this actor: its CPUs
        import tbi_env  # noqa: F401  (registration)
        from tbi_env.envs.vector import TrackMaintenanceVectorEnv

        # the env's own refusal of its arguments is raised by spaces() (the first call), as the env raised
        # it: an exception in an actor's __init__ reaches the driver only as ActorDiedError text
        self.error: Exception | None = None
        try:
            self.venv = TrackMaintenanceVectorEnv(
                n, n_threads=n_threads, autoreset_mode=AutoresetMode.DISABLED, **dict(env_kwargs)
            )
        except Exception as exc:
            self.error = exc
            return
        self.envs = self.venv.envs
        self.scenarios = None if scenarios is None else [list(s) for s in scenarios]
        self.split = split
        self._next = [0] * n

    def spaces(self):
        if self.error is not None:
            raise self.error
        return self.venv.single_observation_space, self.venv.single_action_space, self.venv.render_mode

    def _reset_env(self, i: int, seed: int | None = None, options: dict | None = None):
        if self.scenarios is not None:  # as NativeVecEnv._reset_env
            cyc = self.scenarios[i]
            k = cyc[self._next[i] % len(cyc)]
            self._next[i] += 1
            options = dict(options or {})
            options.setdefault("scenario", k)
            options.setdefault("split", self.split)
        return self.venv.reset_sub_env(i, seed=seed, options=options)

    def reset(self, seeds: Sequence[int | None], options: Sequence[dict | None]):
        return [
            self._reset_env(i, seed=s, options=o) for i, (s, o) in enumerate(zip(seeds, options, strict=True))
        ]

    def step(self, actions: Sequence[Any]):
        out = []
        for i, (obs, reward, terminated, truncated, info) in enumerate(
            self.venv.step_sub_envs(list(actions))
        ):
            reset = self._reset_env(i) if (terminated or truncated) else None
            out.append((obs, float(reward), bool(terminated), bool(truncated), info, reset))
        return out

    def get_attr(self, name: str, i: int):
        return self.envs[i].get_wrapper_attr(name)

    def set_attr(self, name: str, value: Any, i: int) -> None:
        setattr(self.envs[i], name, value)

    def env_method(self, name: str, i: int, args: tuple, kwargs: dict):
        return self.envs[i].get_wrapper_attr(name)(*args, **kwargs)

    def is_instance(self, cls: type, i: int) -> bool:
        return isinstance(self.envs[i], cls)

    def render(self, i: int):
        return self.envs[i].render()

    def close(self) -> None:
        if self.error is None:
            self.venv.close()


class RayVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``n_envs`` ``tbi_env/TrackMaintenance-v0`` sub-envs in ``n_workers`` Ray actors.

    :param n_envs: number of sub-envs (as ``NativeVecEnv``'s ``n_envs``).
    :param n_workers: number of Ray actors (``None``: ``min(n_envs, CPUs of the cluster / n_threads)``, at
        least 1); actor ``w`` steps the sub-envs :func:`block_bounds` gives it with one batched solve.
        The results do not depend on it.
    :param address: the cluster (:func:`connect_ray`; ignored when this process is already connected).
    :param env_kwargs: keyword arguments of ``TrackMaintenanceEnv`` (the same for every sub-env).
    :param n_threads: threads of each actor's batched solve; each actor reserves that many of the
        cluster's CPUs (``num_cpus``). The results do not depend on it.
    :param monitor, monitor_paths, info_keywords, monitor_append, scenarios, split: as for
        :class:`agents.vec_env.NativeVecEnv` (the Monitor CSVs are written by this, the driver, process).
    :param spread: place the actors with Ray's ``"SPREAD"`` strategy (over the cluster's nodes) instead
        of Ray's default packing.
    :param start_timeout_s: seconds to wait for the actors to start [s]; a cluster without the CPUs for
        them raises ``RuntimeError`` after it (instead of waiting forever).
    """

    def __init__(
        self,
        n_envs: int,
        *,
        n_workers: int | None = None,
        address: str | None = None,
        env_kwargs: Mapping[str, Any] | None = None,
        n_threads: int = 1,
        monitor: bool = True,
        monitor_paths: Sequence[str | None] | None = None,
        info_keywords: Sequence[str] = (),
        scenarios: Sequence[Sequence[int]] | None = None,
        split: str = "validation",
        monitor_append: bool = False,
        spread: bool = True,
        start_timeout_s: float = 120.0,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if isinstance(n_threads, bool) or not isinstance(n_threads, (int, np.integer)) or n_threads < 1:
            raise ValueError(f"n_threads must be an integer >= 1, got {n_threads!r}")
        if n_workers is not None:
            block_bounds(int(n_envs), n_workers)  # checks n_workers
        if not (isinstance(start_timeout_s, (int, float)) and math.isfinite(start_timeout_s)) or (
            start_timeout_s <= 0
        ):
            raise ValueError(f"start_timeout_s must be a finite number > 0 [s], got {start_timeout_s!r}")
        n_envs, n_threads = int(n_envs), int(n_threads)
        if monitor_paths is not None and len(monitor_paths) != n_envs:
            raise ValueError(f"monitor_paths must hold {n_envs} entries, got {len(monitor_paths)}")
        if scenarios is not None:
            scenarios = [[int(k) for k in s] for s in scenarios]
            if len(scenarios) != n_envs or any(not s for s in scenarios):
                raise ValueError(f"scenarios must hold {n_envs} non-empty lists of scenario indices")
            if split == "test":
                raise ValueError(
                    "split: the test scenarios are for the benchmark only, not for training-time evaluation"
                )
        ray = connect_ray(address)
        self._ray = ray
        if n_workers is None:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            n_workers = max(1, min(n_envs, cpus // n_threads))
        self.n_workers = int(n_workers)
        self.n_threads = n_threads
        self.blocks = block_bounds(n_envs, self.n_workers)
        self._where = [(w, i - lo) for w, (lo, hi) in enumerate(self.blocks) for i in range(lo, hi)]

        options: dict[str, Any] = {"num_cpus": n_threads, "max_restarts": 0}
        if spread:
            options["scheduling_strategy"] = "SPREAD"
        actor_cls = ray.remote(_SubEnvBlock).options(**options)
        kw = dict(env_kwargs or {})
        self._actors = [
            actor_cls.remote(hi - lo, kw, n_threads, None if scenarios is None else scenarios[lo:hi], split)
            for lo, hi in self.blocks
        ]
        self._closed = False
        try:
            spaces = ray.get([a.spaces.remote() for a in self._actors], timeout=float(start_timeout_s))
        except ray.exceptions.GetTimeoutError:
            self._kill()
            raise RuntimeError(
                f"{self.n_workers} Ray actors of {n_threads} CPU(s) each did not start within "
                f"{start_timeout_s} s; the cluster has {ray.cluster_resources().get('CPU', 0):g} CPUs "
                "(fewer workers: --ray-workers)"
            ) from None
        except Exception as exc:
            self._kill()
            raise _unwrap(ray, exc) from None
        obs_space, act_space, self.render_mode = spaces[0]
        super().__init__(n_envs, obs_space, act_space)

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
        self.scenarios = scenarios
        self.split = split
        self._pending: list[Any] | None = None
        self.buf_obs = np.zeros((n_envs, *self.observation_space.shape), dtype=self.observation_space.dtype)
        self.buf_dones = np.zeros((n_envs,), dtype=bool)
        self.buf_rews = np.zeros((n_envs,), dtype=np.float32)
        self.buf_infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]

    # ---------------------------------------------------------------------------------- helpers
    def _get(self, refs):
        """The results of ``refs`` in order; every one is fetched even after an error (the first raised)."""
        out, first = [], None
        for r in refs:
            try:
                out.append(self._get_one(r))
            except Exception as exc:
                first = exc if first is None else first
        if first is not None:
            raise first
        return out

    def _get_one(self, ref):
        try:
            return self._ray.get(ref)
        except self._ray.exceptions.RayActorError as exc:
            raise RuntimeError(
                f"a Ray actor holding sub-envs of this vec env died ({type(exc).__name__}); their episode "
                "state is lost: continue from the run's last checkpoint (train.py --resume)"
            ) from None
        except Exception as exc:
            raise _unwrap(self._ray, exc) from None

    def _kill(self) -> None:
        for a in getattr(self, "_actors", []):
            try:
                self._ray.kill(a)
            except Exception:  # already dead
                pass
        self._actors = []

    def _targets(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def _per_env(self, method: str, indices, *args) -> list[Any]:
        refs = []
        for i in self._targets(indices):
            w, j = self._where[i]
            refs.append(getattr(self._actors[w], method).remote(*args, j))
        return self._get(refs)

    # ----------------------------------------------------------------------------------- resets
    def reset(self):
        if self._recorders is not None:
            for r in self._recorders:
                r.on_reset()
        refs = [
            a.reset.remote(self._seeds[lo:hi], [o if o else None for o in self._options[lo:hi]])
            for a, (lo, hi) in zip(self._actors, self.blocks, strict=True)
        ]
        i = 0
        for block in self._get(refs):
            for obs, info in block:
                self.buf_obs[i] = obs
                self.reset_infos[i] = info
                i += 1
        self._reset_seeds()
        self._reset_options()
        return np.copy(self.buf_obs)

    # ------------------------------------------------------------------------------------ steps
    def step_async(self, actions: np.ndarray) -> None:
        if self._pending is not None:
            raise RuntimeError("step_async() called twice without step_wait()")
        acts = [actions[i] for i in range(self.num_envs)]
        self._pending = [
            a.step.remote(acts[lo:hi]) for a, (lo, hi) in zip(self._actors, self.blocks, strict=True)
        ]

    def step_wait(self):
        if self._pending is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        refs, self._pending = self._pending, None
        i = 0
        for block in self._get(refs):
            for *result, reset in block:
                record_sb3_step(self, i, tuple(result), lambda i=i, reset=reset: self._actor_reset(i, reset))
                i += 1
        obs_out, rews, dones = np.copy(self.buf_obs), np.copy(self.buf_rews), np.copy(self.buf_dones)
        return obs_out, rews, dones, deepcopy(self.buf_infos)

    def _actor_reset(self, i: int, reset: tuple) -> tuple:
        """The auto-reset ``(obs, info)`` env ``i``'s actor already made, told to its recorder."""
        if self._recorders is not None:
            self._recorders[i].on_reset()
        return reset

    # --------------------------------------------------------------------------------- the rest
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._recorders is not None:
            for r in self._recorders:
                r.close()
        try:
            self._ray.get([a.close.remote() for a in self._actors], timeout=30)
        except Exception:  # a dead actor: nothing to close
            pass
        self._kill()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return self._per_env("render", None)

    def get_attr(self, attr_name: str, indices: int | Iterable[int] | None = None) -> list[Any]:
        return self._per_env("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: int | Iterable[int] | None = None) -> None:
        self._per_env("set_attr", indices, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: int | Iterable[int] | None = None, **method_kwargs
    ) -> list[Any]:
        refs = []
        for i in self._targets(indices):
            w, j = self._where[i]
            refs.append(self._actors[w].env_method.remote(method_name, j, method_args, method_kwargs))
        return self._get(refs)

    def env_is_wrapped(self, wrapper_class: type, indices: int | Iterable[int] | None = None) -> list[bool]:
        """True where the sub-env is an instance of ``wrapper_class``, or it is ``Monitor`` and stats are
        recorded (as :meth:`agents.vec_env.NativeVecEnv.env_is_wrapped`)."""
        if self.monitor and issubclass(Monitor, wrapper_class):
            return [True for _ in self._targets(indices)]
        return self._per_env("is_instance", indices, wrapper_class)

    # Monitor-like accessors (per sub-env)
    def get_episode_rewards(self) -> list[list[float]]:
        return [] if self._recorders is None else [list(r.episode_returns) for r in self._recorders]

    def get_episode_lengths(self) -> list[list[int]]:
        return [] if self._recorders is None else [list(r.episode_lengths) for r in self._recorders]

    def __repr__(self) -> str:
        return f"RayVecEnv(n_envs={self.num_envs}, n_workers={self.n_workers}, n_threads={self.n_threads})"


def _unwrap(ray, exc: BaseException) -> BaseException:
    """The user-facing error of a failed Ray call: the actor's own exception where Ray carries one."""
    if isinstance(exc, ray.exceptions.RayTaskError):
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            return cause
    return exc
