"""One evaluation path for every policy: baselines, the oracle and saved PPO models.

Every policy is run on the same fixed, versioned scenarios of one split
(``env.reset(options={"scenario": k, "split": split})``), one episode per scenario — common random
numbers: speed, track condition, irregularity sample and measurement noise are identical for every
policy, so per-scenario differences are paired.

The loop is the SB3 one (``predict`` → ``step``); a *privileged* policy (the oracle) additionally gets
``policy.observe_env(env)`` before each ``predict`` to look at the true state. Nothing else differs.

Episodes can be spread over worker processes (:func:`evaluate_policies`, ``n_workers``); results do not
depend on the number of workers or the order (each scenario is reset explicitly, the random baseline
seeds each draw from the observation).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, fields, make_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tbi_env._threads import single_threaded
from tbi_env.envs.reward import REWARD_TERMS

__all__ = [
    "ENV_ID",
    "EpisodeRecord",
    "SB3Policy",
    "env_limits",
    "evaluate_policy",
    "evaluate_many",
    "evaluate_policies",
    "make_eval_env",
    "read_csv",
    "set_single_thread",
    "write_csv",
]

ENV_ID = "tbi_env/TrackMaintenance-v0"


def set_single_thread() -> None:
    """One BLAS/OpenMP/torch thread in this process and its workers (call in the main and in every worker).

    :func:`tbi_env._threads.single_threaded` (thread variables kept where the user set them).
    """
    single_threaded()


def make_eval_env(env_kwargs: Mapping[str, Any] | None = None):
    """``gymnasium.make(ENV_ID, **env_kwargs)`` (registers the env by importing tbi_env)."""
    import gymnasium

    import tbi_env  # noqa: F401  (registration)

    return gymnasium.make(ENV_ID, **dict(env_kwargs or {}))


def env_limits(env) -> dict[str, float]:
    """The env's own limits: car body acceleration [m/s²] and unloading ratio [-]."""
    u = env.unwrapped
    return {
        "carbody_acceleration_limit": float(u.carbody_acceleration_limit),
        "unloading_ratio_limit": float(u.unloading_ratio_limit),
    }


def judged_keys(env) -> dict[str, str]:
    """The info keys an episode record reads: what the env's reward judges against its limits
    (``TrackMaintenanceEnv.judged_info_keys``; v0's raw keys for an env without the attribute)."""
    from tbi_env.envs.reward import RewardFn

    return dict(getattr(env.unwrapped, "judged_info_keys", RewardFn.judged_info_keys))


_RECORD_HEAD = (
    ("policy", "str"),
    ("split", "str"),
    ("scenario", "int"),
    ("episode_return", "float"),  # sum of rewards [-]
    ("n_passages", "int"),  # steps in the episode [-]
    ("maintenance_cost_eur", "float"),  # summed over passages [EUR]
)
_RECORD_TAIL = (  # the judged quantities: v0 raw peaks, v1 the standard metrics (judged_keys)
    ("carbody_acceleration_max", "float"),  # max over passages [m/s^2]
    ("unloading_ratio_max", "float"),  # max over passages [-]
    ("carbody_exceedances", "int"),  # passages with car body acceleration above the limit [-]
    ("unloading_exceedances", "int"),  # passages with unloading ratio above the limit [-]
    ("wheel_jumps", "int"),  # passages in which the reward judges a wheel lift [-]
    ("speed_kmh", "float"),  # train speed of the first passage [km/h]
    ("actions", "str"),  # actions per passage, one digit (action code) per band, ";" between passages
)

EpisodeRecord = make_dataclass(
    "EpisodeRecord",
    [*_RECORD_HEAD, *((k, "float") for k in REWARD_TERMS), *_RECORD_TAIL],
    frozen=True,
    kw_only=True,
    namespace={
        "__doc__": """One evaluated episode (one scenario) of one policy; one CSV row.

    Fields, in CSV column order: ``policy``, ``split``, ``scenario``, ``episode_return`` (sum of rewards
    [-]), ``n_passages``, ``maintenance_cost_eur`` (summed over passages [EUR]), one column per reward term
    of :data:`tbi_env.envs.reward.REWARD_TERMS` (``reward_cost``, ``reward_comfort``, ``reward_safety``:
    each summed over passages [-]; the columns follow the reward's term names), ``carbody_acceleration_max``
    (max over passages [m/s^2]), ``unloading_ratio_max`` (max over passages [-]), ``carbody_exceedances``
    / ``unloading_exceedances`` (passages above the limit), ``wheel_jumps`` (passages in which the reward
    judges a wheel lift), ``speed_kmh`` (first passage [km/h]) and ``actions`` (one digit, the action code,
    per band; ``;`` between passages).

    The peaks, exceedances and wheel jumps are of what the env's reward judges (:func:`judged_keys`). On
    ``TrackMaintenance-v0`` these are the raw peaks and a lost contact at any sample. On
    ``TrackMaintenance-v1`` they are the standard metrics: the Wb-weighted car body peak, the unloading ratio
    of the 20 Hz low-passed wheel forces and ``wheel_lifted`` (a lift of at least 0.1 mm for 25 ms). The
    field names stay v0's, so the CSV columns of both versions are the same.

    With ``passages > 1`` the episode has several steps: costs and reward terms are summed, the
    exceedance fields count passages.
    """
    },
)
EpisodeRecord.__module__ = __name__  # picklable as agents.evaluation.EpisodeRecord (worker processes)


def evaluate_policy(
    policy,
    scenarios: Sequence[int],
    *,
    split: str = "test",
    env=None,
    env_kwargs: Mapping[str, Any] | None = None,
    name: str | None = None,
    deterministic: bool = True,
    progress=None,
) -> list[EpisodeRecord]:
    """Run ``policy`` for one episode on each scenario of ``split``.

    Parameters
    ----------
    policy : object with ``predict``
        Baseline, oracle, :class:`SB3Policy` or an SB3 model.
    scenarios : sequence of int
        Scenario indices of the split.
    split : {"train", "validation", "test"}
    env : gymnasium.Env, optional
        Environment to use; made from ``env_kwargs`` when None (and closed afterwards).
    name : str, optional
        Policy name for the records (default ``policy.name`` or the class name).
    progress : callable, optional
        Called with no argument after each episode.
    """
    own_env = env is None
    if own_env:
        env = make_eval_env(env_kwargs)
    try:
        limits = {**env_limits(env), "keys": judged_keys(env)}
        pname = name or getattr(policy, "name", None) or type(policy).__name__
        records = []
        for k in scenarios:
            records.append(_run_episode(policy, env, int(k), split, pname, limits, deterministic))
            if progress is not None:
                progress()
        return records
    finally:
        if own_env:
            env.close()


def _run_episode(policy, env, k, split, pname, limits, deterministic) -> EpisodeRecord:
    obs, _ = env.reset(options={"scenario": k, "split": split})
    state, episode_start = None, np.ones((1,), dtype=bool)
    ret = cost = 0.0
    terms = dict.fromkeys(REWARD_TERMS, 0.0)  # summed reward terms, in the reward's term order
    cb_max = ur_max = 0.0
    n = cb_ex = ur_ex = jumps = 0
    speed = math.nan
    acts = []
    keys = limits["keys"]  # the info keys the reward judges (judged_keys)
    done = False
    while not done:
        if hasattr(policy, "observe_env"):
            policy.observe_env(env)
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        action = np.asarray(action, dtype=np.int64).reshape(-1)
        obs, reward, terminated, truncated, info = env.step(action)
        episode_start = np.zeros((1,), dtype=bool)
        done = bool(terminated or truncated)
        n += 1
        ret += float(reward)
        cost += float(info["maintenance_cost_eur"])
        for key in terms:
            terms[key] += float(info[key])
        cb = float(info[keys["carbody_acceleration"]])
        ur = float(info[keys["unloading_ratio"]])
        cb_max, ur_max = max(cb_max, cb), max(ur_max, ur)
        cb_ex += int(cb > limits["carbody_acceleration_limit"])
        ur_ex += int(ur > limits["unloading_ratio_limit"])
        jumps += int(bool(info[keys["wheel_lift"]]))
        if n == 1:
            speed = float(info["speed_kmh"])
        acts.append("".join(str(int(a)) for a in action))
    return EpisodeRecord(
        policy=pname,
        split=split,
        scenario=k,
        episode_return=ret,
        n_passages=n,
        maintenance_cost_eur=cost,
        **terms,
        carbody_acceleration_max=cb_max,
        unloading_ratio_max=ur_max,
        carbody_exceedances=cb_ex,
        unloading_exceedances=ur_ex,
        wheel_jumps=jumps,
        speed_kmh=speed,
        actions=";".join(acts),
    )


class SB3Policy:
    """A saved stable-baselines3 model as a picklable policy (loaded lazily, e.g. in a worker).

    **A model zip holds pickles and executes code when it is loaded** (``PPO.load``), and so does an SB3
    ``vecnormalize.pkl``: load only files you trust. The constructor checks the zip without loading it
    (:func:`agents.model_files.check_model_zip`) and reads the normalisation statistics, so a bad file is
    refused before anything is evaluated.

    Parameters
    ----------
    path : str or Path
        ``.zip`` written by ``model.save``.
    name : str, optional
        Name in the benchmark table (default ``"ppo:<folder>/<file stem>"``).
    vecnormalize : str or Path, optional
        Observation-normalisation statistics to apply: a ``.json`` file of
        :class:`agents.model_files.NormalizationStats`, or a legacy SB3 ``.pkl`` (unpickled: naming it
        is the explicit request). Default: the JSON statistics saved next to the model by ``train.py``
        (``vecnormalize.json``, or ``<prefix>_vecnormalize_<n>_steps.json`` for a checkpoint), if any.
    allow_pickle : bool
        Without ``vecnormalize`` and without JSON statistics next to the model, read a legacy
        ``vecnormalize.pkl`` next to it (default False: such a model is refused with a message that
        says how to proceed).
    action_set : str, Path or agents.action_set.ActionSet, optional
        For a model that acts in ``Discrete(k)`` (``train.py --action-set``): the action table
        (:mod:`agents.action_set`) that maps its actions to the env's ``MultiDiscrete`` ones, a saved
        ``action_set.json`` (which states the env's ``nvec``) or a checked table. Default: the
        ``action_set.json`` saved next to the model. Such a model without its table is refused, and so is
        a table given for (or lying next to) a ``MultiDiscrete`` model. With a table, :meth:`predict`
        returns the env's actions and ``info["nvec"]`` is the table's (the env's) ``nvec``.
    """

    def __init__(
        self,
        path,
        name: str | None = None,
        *,
        vecnormalize=None,
        allow_pickle: bool = False,
        action_set=None,
    ):
        from agents import model_files as F

        self.path = Path(path)
        self.info = F.check_model_zip(self.path, name="path")
        self.name = name or f"ppo:{self.path.parent.name}/{self.path.stem}"
        self.stats = None
        self.stats_path = None
        if vecnormalize is not None:
            self.stats_path = Path(vecnormalize)
            if self.stats_path.suffix == ".pkl":
                self.stats = F.load_pickled_vecnormalize(self.stats_path)
            else:
                self.stats = F.load_stats(self.stats_path)
        else:
            self.stats_path = F.stats_next_to(self.path)
            if self.stats_path is not None:
                self.stats = F.load_stats(self.stats_path)
            else:
                pkl = F.pickle_next_to(self.path)
                if pkl is not None and not allow_pickle:
                    raise ValueError(
                        f"path: {str(pkl)!r} next to the model holds its normalisation statistics as a "
                        f"pickle ({F.PICKLE_WARNING}); it is read only when asked: allow it (benchmark "
                        "--allow-pickle) or name it (vecnormalize=...)"
                    )
                if pkl is not None:
                    self.stats_path = pkl
                    self.stats = F.load_pickled_vecnormalize(pkl)
        shape = self.info.get("obs_shape")
        st_shape = None if self.stats is None else self.stats.obs_shape
        if st_shape is not None and shape is not None and st_shape != tuple(shape):
            raise ValueError(
                f"path: the statistics {str(self.stats_path)!r} are for observations of shape "
                f"{st_shape}, the model's are {tuple(shape)}"
            )
        self.action_set, self.action_set_path = self._read_action_set(action_set)
        self._model = None

    def _read_action_set(self, given):
        """The model's action table (or None for a ``MultiDiscrete`` model), checked against the model."""
        from agents.action_set import ACTION_SET_FILE, ActionSet, action_set_next_to, load_action_set

        n = self.info.get("n_actions")
        table = given if isinstance(given, ActionSet) else None
        where = None if given is None or table is not None else Path(given)
        if n is None:
            if where is None and (found := action_set_next_to(self.path)) is not None:
                raise ValueError(
                    f"path: {str(found)!r} lies next to the model, but the model acts in "
                    f"MultiDiscrete({self.info.get('nvec')}), not in Discrete(k) over an action set: a model "
                    "of another run in this folder?"
                )
            if given is not None:
                raise ValueError(
                    f"action_set: {str(where or 'the table')!r} is for a Discrete(k) model; the model "
                    f"{str(self.path)!r} acts in MultiDiscrete({self.info.get('nvec')})"
                )
            return None, None
        if where is None and table is None:
            where = action_set_next_to(self.path)
            if where is None:
                raise ValueError(
                    f"path: the model {str(self.path)!r} acts in Discrete({n}) (trained with train.py "
                    f"--action-set) and needs its action table, {ACTION_SET_FILE} next to it (none found); "
                    "copy it there or name it (action_set=...)"
                )
        aset = table if table is not None else load_action_set(where, None, name="action_set")
        if aset.k != n:
            raise ValueError(
                f"action_set: {str(where or 'the table')!r} holds {aset.k} actions, the model acts in "
                f"Discrete({n})"
            )
        self.info = {**self.info, "nvec": [int(x) for x in aset.nvec]}
        return aset, where

    def __getstate__(self):
        state = {"path": self.path, "name": self.name, "info": self.info, "stats": self.stats}
        if self.action_set is not None:
            state["action_set"] = self.action_set
        return state

    def __setstate__(self, state):
        self.path, self.name = state["path"], state["name"]
        self.info, self.stats = state["info"], state["stats"]
        self.action_set = state.get("action_set")
        self.stats_path = self.action_set_path = None
        self._model = None

    def describe(self) -> dict:
        d = {
            "name": self.name,
            "path": str(self.path),
            "num_timesteps": self.info.get("num_timesteps"),
            "normalization": None if self.stats_path is None else str(self.stats_path),
        }
        if self.action_set is not None:  # only then: the description of other models is unchanged
            d["action_set"] = {
                "path": None if self.action_set_path is None else str(self.action_set_path),
                "actions": self.action_set.actions.tolist(),
            }
        return d

    def _load(self):
        if self._model is None:
            from stable_baselines3 import PPO

            self._model = PPO.load(str(self.path), device="cpu")
        return self._model

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        model = self._load()
        obs = np.asarray(observation, dtype=np.float32)
        if self.stats is not None and self.stats.norm_obs:
            obs = self.stats.normalize_obs(obs)
        action, state = model.predict(
            obs, state=state, episode_start=episode_start, deterministic=deterministic
        )
        if self.action_set is not None:  # Discrete(k) index -> the env's MultiDiscrete action
            action = self.action_set.lookup(action)
        return action, state


# --------------------------------------------------------------------------------------------------
# Parallel evaluation
# --------------------------------------------------------------------------------------------------
def _worker_init():
    set_single_thread()


def _eval_chunk(payload):
    """One task of :func:`evaluate_many` (in a worker): the records as dicts (JSON values, for the journal)
    and the result files a privileged policy exports (the oracle's searches, see
    :meth:`agents.oracle.OraclePolicy.export_results`)."""
    policy, scenarios, split, env_kwargs, name = payload
    records = evaluate_policy(policy, scenarios, split=split, env_kwargs=env_kwargs, name=name)
    files = policy.export_results() if hasattr(policy, "export_results") else {}
    return {"records": [asdict(r) for r in records], "files": files}


def _policy_fingerprint(name, policy) -> dict:
    """What defines a policy's episodes, for the journal's fingerprint (not where it caches)."""
    import hashlib

    d = dict(policy.describe()) if hasattr(policy, "describe") else {"type": type(policy).__qualname__}
    d.pop("cache_dir", None)
    path = getattr(policy, "path", None)
    if isinstance(policy, SB3Policy) and path is not None and Path(path).is_file():
        d["sha256"] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return {"name": name, "policy": d}


def evaluate_many(
    jobs: Mapping[str, tuple[Any, Sequence[int]]],
    *,
    split: str = "test",
    env_kwargs: Mapping[str, Any] | None = None,
    n_workers: int = 2,
    chunk: int = 4,
    progress: bool = False,
    executor=None,
    journal=None,
) -> dict[str, list[EpisodeRecord]]:
    """Evaluate several policies, each on its own scenarios, as one job of independent tasks.

    Each task is ``chunk`` scenarios of one policy, with the stable id ``"<policy>|<split>|<scenarios>"``;
    the tasks run on ``executor`` (:mod:`tbi_env.executor`: a local process pool or a Ray cluster; default
    a :class:`~tbi_env.executor.LocalExecutor` of ``n_workers``) and the records do not depend on it, on the
    number of workers or on the completion order (each scenario is reset by its id).

    Parameters
    ----------
    jobs : mapping name -> (policy, scenarios)
        Picklable policies (baselines, :class:`agents.oracle.OraclePolicy`, :class:`SB3Policy`) and the
        scenario indices of ``split`` to run each on.
    n_workers : int
        Worker processes of the default executor (>= 1; 1 runs in this process).
    chunk : int
        Scenarios per task.
    progress : bool
        One progress bar (episodes done / total, ETA) for the whole job.
    executor : tbi_env.executor.Executor, optional
        Where the tasks run (left open: the caller closes it).
    journal : path, optional
        Append-only journal of the completed tasks (:class:`tbi_env.executor.TaskJournal`): a rerun with the
        same policies, scenarios and env skips what it holds (the resume of an interrupted run).

    Returns
    -------
    dict name -> list of EpisodeRecord
        In the mapping's order, each list in its scenarios' order.
    """
    from tbi_env.executor import make_executor, run_tasks

    if int(n_workers) < 1:
        raise ValueError(f"n_workers must be >= 1, got {n_workers}")
    if int(chunk) < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    kw = dict(env_kwargs or {})
    tasks: dict[str, tuple] = {}
    weights: dict[str, int] = {}
    order: dict[str, list[str]] = {}
    for name, (pol, scen) in jobs.items():
        ks = [int(k) for k in scen]
        order[name] = []
        for i in range(0, len(ks), int(chunk)):
            part = ks[i : i + int(chunk)]
            tid = f"{name}|{split}|{','.join(map(str, part))}"
            tasks[tid] = (pol, part, split, kw, name)
            weights[tid] = len(part)
            order[name].append(tid)

    def on_result(tid, res):
        pol = tasks[tid][0]
        if res["files"] and hasattr(pol, "import_results"):
            pol.import_results(res["files"])

    fingerprint = None
    if journal is not None:
        from agents.registry import env_fingerprint

        fingerprint = {
            "policies": [_policy_fingerprint(n, p) for n, (p, _) in jobs.items()],
            "env_kwargs": kw,
            "split": split,
            "env_source": env_fingerprint(),
        }
    own = executor is None
    ex = make_executor(None, int(n_workers)) if own else executor
    try:
        out = run_tasks(
            ex,
            _eval_chunk,
            tasks,
            journal=journal,
            fingerprint=fingerprint,
            weights=weights,
            progress=progress,
            desc="episodes",
            unit="ep",
            on_result=on_result,
        )
    finally:
        if own:
            ex.close()
    return {name: [EpisodeRecord(**r) for tid in order[name] for r in out[tid]["records"]] for name in jobs}


def evaluate_policies(
    policies: Mapping[str, Any],
    scenarios: Sequence[int],
    *,
    split: str = "test",
    env_kwargs: Mapping[str, Any] | None = None,
    n_workers: int = 2,
    chunk: int = 4,
    progress: bool = False,
    executor=None,
    journal=None,
) -> list[EpisodeRecord]:
    """Evaluate several policies on the same scenarios (:func:`evaluate_many`).

    Parameters
    ----------
    policies : mapping name -> policy
        Picklable policies (baselines, :class:`agents.oracle.OraclePolicy`, :class:`SB3Policy`).
    n_workers : int
        Worker processes (>= 1; 1 runs in this process) of the default executor.
    chunk : int
        Scenarios per task sent to a worker.
    executor, journal
        See :func:`evaluate_many`.

    Returns
    -------
    list of EpisodeRecord
        Ordered by policy (in the mapping's order), then scenario.
    """
    scenarios = [int(k) for k in scenarios]
    out = evaluate_many(
        {name: (pol, scenarios) for name, pol in policies.items()},
        split=split,
        env_kwargs=env_kwargs,
        n_workers=n_workers,
        chunk=chunk,
        progress=progress,
        executor=executor,
        journal=journal,
    )
    return [r for name in policies for r in out[name]]


# --------------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------------
CSV_FIELDS = tuple(f.name for f in fields(EpisodeRecord))


def _open_text(path: Path, mode: str):
    """Text handle of a CSV file; ``*.gz`` is gzip (written without a time stamp: same records, same
    bytes)."""
    import gzip

    if path.suffix != ".gz":
        return open(path, mode, newline="")
    if mode == "r":
        return gzip.open(path, "rt", newline="")
    return io.TextIOWrapper(gzip.GzipFile(path, "wb", mtime=0, compresslevel=9), newline="")


def write_csv(records: Sequence[EpisodeRecord], path) -> Path:
    """Write per-episode records to CSV (one row per policy and scenario); gzip-compressed for ``*.gz``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _open_text(path, "w") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in records:
            w.writerow(asdict(r))
    return path


def read_csv(path) -> list[EpisodeRecord]:
    """Read records written by :func:`write_csv` (also ``*.gz``)."""
    types = {f.name: f.type for f in fields(EpisodeRecord)}
    conv = {"str": str, "int": int, "float": float}
    out = []
    with _open_text(Path(path), "r") as fh:
        for row in csv.DictReader(fh):
            out.append(EpisodeRecord(**{k: conv[types[k]](v) for k, v in row.items()}))
    return out
