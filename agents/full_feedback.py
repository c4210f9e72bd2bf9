"""Full-feedback data: the reward of *every* action of a scenario, from the oracle's search.

The oracle (:mod:`agents.oracle`) screens all ``K**n`` actions of a scenario by superposition of at most
``2 + (K - 1) n`` linear solves, then fully solves the contact-losing actions that could still win. That
search already knows, for every action, either its exact reward, a proven upper bound, or a full nonlinear
solve. :func:`full_feedback` returns all of it for one scenario (the same code path as
:func:`agents.oracle.oracle_search`, whose result it also carries); :func:`generate_dataset` runs it on many
scenarios of a split, in parallel, into one ``.npz`` file with a JSON sidecar, for fitting the
observation-only baselines of :mod:`agents.fitted` ("contextual bandit with full feedback").

What each reward entry is
-------------------------
For action ``i`` of a scenario:

- ``full_solved[i]``: the reward of a full nonlinear solve of the action's passage profile (the solve
  ``env.step`` makes, bit for bit): the candidates the oracle's :func:`~agents.oracle.select_best` solved,
  and the chosen action (its verification solve). ``rewards[i]`` and ``terms[i]`` are that solve's.
- else ``exact[i]``: the superposed linear response keeps every wheel in contact over the whole passage,
  on the bridge *and* on the approach track, so the linear solution *is* the nonlinear one and
  ``rewards[i]`` is exact up to rounding (the superposition's, ~1e-11 relative).
- else ``lost_off_bridge[i]``: the superposition keeps contact on the bridge but a wheel loses it on the
  approach track (:func:`agents.oracle.contact_lost_off_bridge`); the nonlinear solve lifts that wheel and
  its on-bridge response differs (measured: 1e-3 relative in the car body peak on the small test model).
  ``rewards[i]`` is the linear value, an *estimate*; ``upper_bound[i]`` the oracle's bound (oracle
  version 4: the cost term alone, or where it could win the exact peaks before the first loss of contact,
  :func:`agents.oracle.first_loss_prefix`). Datasets of oracle version 3 (whose search took these rewards
  as exact, and its ``proven`` with them) have ``inf`` there.
- else (contact lost on the bridge, not solved): ``rewards[i]`` is the oracle's *estimate* (the linear peaks,
  unloading ratio 1 and a lift of about the linear tension over the Hertz stiffness; used only to order the
  search) and ``upper_bound[i]`` the oracle's bound (unloading ratio 1, no car body acceleration, no lift,
  where the superposition loses contact on the bridge first; else as for ``lost_off_bridge``).

``upper_bound`` equals the linear reward where ``exact``. When a linear solve of the scenario fails
(``fallback``), only the fallback candidates of the oracle are known (do-nothing and every single-band
treatment, fully solved); every other entry is NaN with an infinite bound. ``best_index``,
``best_reward`` and ``proven`` are those of :func:`agents.oracle.oracle_search`.

The dataset file
----------------
``generate_dataset`` writes ``<name>.npz`` (``numpy.load(path)``, no pickles) with these arrays (``n_s``
scenarios, ``n_a = K**n`` actions, ``n_terms`` reward terms):

===================  ============================  =====================================================
array                shape, dtype                  meaning
===================  ============================  =====================================================
``obs``              (n_s, n_obs) float32          the observation ``reset`` returned
``actions``          (n_a, n_bands) int64          every action, :func:`agents.oracle.all_actions` order
``rewards``          (n_s, n_a) float64            reward of every action (see above)
``terms``            (n_s, n_a, n_terms) float64   its reward terms (``info["reward_<name>"]``)
``term_names``       (n_terms,) str                their info keys, in summation order
``exact``            (n_s, n_a) bool               superposed response keeps contact: reward exact
``full_solved``      (n_s, n_a) bool               reward from a full nonlinear solve
``upper_bound``      (n_s, n_a) float64            the oracle's upper bound of the true reward
``lost_off_bridge``  (n_s, n_a) bool               contact lost on the approach only (not exact)
``scenarios``        (n_s,) int64                  scenario index within the split
``best_index``       (n_s,) int64                  the oracle's action (row of ``actions``)
``best_reward``      (n_s,) float64                its reward (full solve)
``proven``           (n_s,) bool                   the oracle's action is proven best
``n_full_solves``    (n_s,) int64                  full solves of the oracle's search
``fallback``         (n_s,) bool                   a linear solve failed (see above)
``split``            () str                        the split
===================  ============================  =====================================================

The sidecar ``<name>.json`` records the env id and kwargs, the env source fingerprint
(:func:`agents.registry.env_fingerprint`), the scenario-set and oracle versions, the tbi_env version, the
generating command line, the scenarios and the sha256 of the ``.npz``; :func:`load_dataset` verifies the
checksum. The ``.npz`` bytes do not depend on the number of workers or the completion order (fixed array
order, fixed zip timestamps). A run writes each finished scenario to ``<name>.parts/`` and a rerun with
the same arguments resumes from it (the folder is removed once the dataset is written). Each invocation
keeps a record there, rewritten after every scenario (what it computed, how long it had run), so the
sidecar's ``runs`` list every invocation, killed ones included.

Command line::

    python -m agents.full_feedback --split train --scenarios 0-499 \\
        --out data/full-feedback/train-0-499.npz --n-workers 2 [--env-kwargs JSON]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import oracle as O

__all__ = [
    "ARRAYS",
    "FORMAT_VERSION",
    "FullFeedback",
    "FullFeedbackDataset",
    "action_index",
    "full_feedback",
    "generate_dataset",
    "load_dataset",
    "main",
    "scenario_feedback",
]

FORMAT_VERSION = 1
"""Version of the dataset format (the sidecar's ``format_version``)."""

ENV_ID = "tbi_env/TrackMaintenance-v0"

#: the arrays of a dataset file, in the order they are written, with their meaning
ARRAYS: dict[str, str] = {
    "obs": "(n_s, n_obs) float32: the observation reset returned",
    "actions": "(n_a, n_bands) int64: every action (agents.oracle.all_actions order)",
    "rewards": "(n_s, n_a) float64: full-solve reward where full_solved, else the superposed one "
    "(exact where exact, an estimate elsewhere)",
    "terms": "(n_s, n_a, n_terms) float64: the reward terms of rewards",
    "term_names": "(n_terms,) str: info keys of the terms, in summation order",
    "exact": "(n_s, n_a) bool: the superposed response keeps contact (reward exact up to rounding)",
    "full_solved": "(n_s, n_a) bool: the reward is from a full nonlinear solve (= env.step)",
    "upper_bound": "(n_s, n_a) float64: the oracle's upper bound of the true reward (= the linear reward "
    "where exact; inf where unknown)",
    "lost_off_bridge": "(n_s, n_a) bool: the superposition keeps contact on the bridge but loses it on the "
    "approach track (not exact; oracle version 3 treated it as exact)",
    "scenarios": "(n_s,) int64: scenario index within the split",
    "best_index": "(n_s,) int64: the oracle's action (row of actions)",
    "best_reward": "(n_s,) float64: its reward (full solve)",
    "proven": "(n_s,) bool: the oracle's action is proven best over all actions",
    "n_full_solves": "(n_s,) int64: full nonlinear solves of the oracle's search",
    "fallback": "(n_s,) bool: a linear solve failed; only the fallback candidates are known",
    "split": "() str: the scenario split",
}

_PER_SCENARIO = (
    "obs",
    "rewards",
    "terms",
    "exact",
    "full_solved",
    "upper_bound",
    "lost_off_bridge",
    "best_index",
    "best_reward",
    "proven",
    "n_full_solves",
    "fallback",
)


@dataclass(frozen=True, kw_only=True, eq=False)
class FullFeedback:
    """The reward of every action of one scenario (see the module docstring for what each entry is).

    Attributes
    ----------
    observation : np.ndarray
        (n_obs,) float32, the observation of the scenario.
    actions : np.ndarray
        (n_a, n_bands) int64, every action.
    rewards, upper_bound : np.ndarray
        (n_a,) float64 [-].
    terms : np.ndarray
        (n_a, n_terms) float64, reward terms [-], named by ``term_names``.
    term_names : tuple of str
        Info keys of the terms (``reward_cost``, ...), in summation order.
    exact, full_solved, lost_off_bridge : np.ndarray
        (n_a,) bool (see the module docstring).
    best_index : int
        Row of ``actions`` the oracle chooses.
    best_reward : float
        Its reward (full solve) [-].
    proven : bool
        The oracle's choice is proven best.
    n_full_solves : int
        Full solves of the search (verification included).
    fallback : str or None
        Why the linear screening failed (None: it did not).
    """

    observation: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terms: np.ndarray
    term_names: tuple[str, ...]
    exact: np.ndarray
    full_solved: np.ndarray
    upper_bound: np.ndarray
    lost_off_bridge: np.ndarray
    best_index: int
    best_reward: float
    proven: bool
    n_full_solves: int
    fallback: str | None = None

    @property
    def best_action(self) -> np.ndarray:
        """(n_bands,) int64, the oracle's action."""
        return self.actions[self.best_index].copy()

    @property
    def known(self) -> np.ndarray:
        """(n_a,) bool: the reward is known (exact or fully solved)."""
        return self.exact | self.full_solved


def action_index(actions, n_choices: int) -> np.ndarray:
    """Row of :func:`agents.oracle.all_actions` of each action (lexicographic, band 0 slowest).

    Parameters
    ----------
    actions : array_like
        (n_bands,) or (m, n_bands) action codes in ``0 .. n_choices - 1``.
    n_choices : int
        Choices per band.
    """
    a = np.asarray(actions, dtype=np.int64)
    if a.ndim not in (1, 2) or a.shape[-1] < 1:
        raise ValueError(f"actions must have shape (n_bands,) or (m, n_bands), got {a.shape}")
    if a.size and (a.min() < 0 or a.max() >= int(n_choices)):
        raise ValueError(f"action codes must be in 0..{int(n_choices) - 1}, got {np.unique(a).tolist()}")
    w = int(n_choices) ** np.arange(a.shape[-1])[::-1]
    return a @ w


def full_feedback(
    env, observation, *, max_full_solves: int = 64, batch_size: int = 8, n_threads: int | None = 1
) -> FullFeedback:
    """The reward of every action of the env's current (reset) scenario.

    Parameters
    ----------
    env : gymnasium.Env
        A ``TrackMaintenance`` env that has been reset (its state is not changed).
    observation : array_like
        (n_obs,) the observation ``reset`` returned (recorded as the scenario's observation).
    max_full_solves, batch_size, n_threads
        As :func:`agents.oracle.oracle_search` (the same search: its action and reward are
        ``best_action`` and ``best_reward``).
    """
    obs = np.asarray(observation, dtype=np.float32)
    n_obs = env.unwrapped.observation_space.shape
    if obs.shape != tuple(n_obs):
        raise ValueError(f"observation must have shape {tuple(n_obs)}, got {obs.shape}")
    O._check_search_args(max_full_solves, batch_size)
    u = env.unwrapped
    k = O.n_choices_of(env)
    actions = O.all_actions(int(u.n_bands), k)
    n_a = actions.shape[0]
    names = tuple(u.reward_terms)
    try:
        s = O._search(
            env,
            max_full_solves=max_full_solves,
            batch_size=batch_size,
            n_threads=n_threads,
        )
    except O._solver_errors() as exc:  # as oracle_search: the fallback candidates, fully solved
        s = O._fallback_core(env, n_threads=n_threads)
        s.fallback = f"{type(exc).__name__}: {exc}"
    rewards = np.full(n_a, np.nan)
    terms = np.full((n_a, len(names)), np.nan)
    ub = np.full(n_a, np.inf)
    exact = np.zeros(n_a, dtype=bool)
    solved = np.zeros(n_a, dtype=bool)
    lost_off = np.zeros(n_a, dtype=bool)

    def row(t: Mapping[str, float]) -> list[float]:
        if tuple(t) != names:
            raise RuntimeError(f"reward terms {tuple(t)} differ from the env's reward_terms {names}")
        return [float(t[n]) for n in names]

    if s.fallback is None:
        if not np.array_equal(s.actions, actions):
            raise RuntimeError("the oracle screened another action table than all_actions")
        rewards[:] = s.lin
        terms[:] = [row(t) for t in s.lin_terms]
        lost_off[:] = s.lost_off_bridge
        exact[:] = ~s.lost
        ub[:] = s.upper_bound  # the oracle's bound where contact is lost (on the bridge or the approach)
        where = np.arange(n_a)
    else:
        where = action_index(s.actions, k)  # the fallback candidates' rows
    # the full solves: select_best's and the verification solve of the chosen action
    for i, r in {**s.full_rewards, s.best_index: s.best_reward}.items():
        j = int(where[i])
        rewards[j] = float(r)
        terms[j] = row(s.full_terms[i])
        solved[j] = True
    return FullFeedback(
        observation=obs,
        actions=actions,
        rewards=rewards,
        terms=terms,
        term_names=names,
        exact=exact,
        full_solved=solved,
        upper_bound=ub,
        lost_off_bridge=lost_off,
        best_index=int(where[s.best_index]),
        best_reward=float(s.best_reward),
        proven=bool(s.proven),
        n_full_solves=int(s.n_full_solves),
        fallback=s.fallback,
    )


def scenario_feedback(env, split: str, index: int, **kw: Any) -> FullFeedback:
    """Reset ``env`` to scenario ``index`` of ``split`` and return its :func:`full_feedback`."""
    obs, _ = env.reset(options={"scenario": int(index), "split": split})
    return full_feedback(env, obs, **kw)


# --------------------------------------------------------------------------------------------------
# The dataset
# --------------------------------------------------------------------------------------------------
_ENV_CACHE: dict[str, Any] = {}


def _worker_env(env_kwargs: Mapping[str, Any]):
    """One env per worker process and env kwargs (made once, reset per scenario)."""
    from agents.evaluation import make_eval_env

    key = json.dumps(dict(env_kwargs), sort_keys=True)
    if key not in _ENV_CACHE:
        _ENV_CACHE.clear()
        _ENV_CACHE[key] = make_eval_env(env_kwargs)
    return _ENV_CACHE[key]


def _feedback_task(payload) -> dict[str, Any]:
    """One scenario's feedback as plain arrays (a task of :func:`generate_dataset`)."""
    env_kwargs, split, k, max_full_solves, batch_size = payload
    env = _worker_env(env_kwargs)
    fb = scenario_feedback(env, split, k, max_full_solves=max_full_solves, batch_size=batch_size)
    return _scenario_arrays(fb)


def _scenario_arrays(fb: FullFeedback) -> dict[str, Any]:
    return {
        "obs": fb.observation,
        "rewards": fb.rewards,
        "terms": fb.terms,
        "exact": fb.exact,
        "full_solved": fb.full_solved,
        "upper_bound": fb.upper_bound,
        "lost_off_bridge": fb.lost_off_bridge,
        "best_index": np.int64(fb.best_index),
        "best_reward": np.float64(fb.best_reward),
        "proven": np.bool_(fb.proven),
        "n_full_solves": np.int64(fb.n_full_solves),
        "fallback": np.bool_(fb.fallback is not None),
    }


_DTYPES = {
    "obs": np.float32,
    "rewards": np.float64,
    "terms": np.float64,
    "exact": np.bool_,
    "full_solved": np.bool_,
    "upper_bound": np.float64,
    "lost_off_bridge": np.bool_,
    "best_index": np.int64,
    "best_reward": np.float64,
    "proven": np.bool_,
    "n_full_solves": np.int64,
    "fallback": np.bool_,
}


def _write_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """An ``.npz`` (``numpy.load`` reads it) whose bytes depend only on the arrays: fixed member order and
    timestamps, deflate-compressed, no pickles."""
    from agents.model_files import atomic_path

    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asarray(arr), allow_pickle=False)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sidecar_path(path) -> Path:
    """The JSON sidecar of a dataset file (``name.npz`` -> ``name.json``)."""
    return Path(path).with_suffix(".json")


def _check_out(out) -> Path:
    out = Path(out)
    if out.suffix != ".npz":
        raise ValueError(f"out must be a path ending in .npz, got {str(out)!r}")
    if out.exists() and not out.is_file():
        raise ValueError(f"out: {str(out)!r} exists and is not a file")
    return out


def generate_dataset(
    scenarios: Sequence[int],
    *,
    out,
    split: str = "train",
    env_kwargs: Mapping[str, Any] | None = None,
    n_workers: int = 2,
    max_full_solves: int = 64,
    batch_size: int = 8,
    executor=None,
    ray_address: str | None = None,
    resume: bool = True,
    progress: bool = False,
    command: str | None = None,
    log=None,
) -> Path:
    """The full feedback of ``scenarios`` of ``split`` into ``out`` (``.npz``) and its JSON sidecar.

    Parameters
    ----------
    scenarios : sequence of int
        Scenario indices of ``split`` (distinct; written in this order).
    out : path
        The ``.npz`` file (its folder is created); the sidecar is ``out`` with ``.json``.
    split : str
        ``"train"`` (default), ``"validation"`` or ``"test"``.
    env_kwargs : dict, optional
        Keyword arguments of ``gymnasium.make("tbi_env/TrackMaintenance-v0", ...)``.
    n_workers : int
        Worker processes of the default executor (1 .. 256; 1 runs in this process).
    max_full_solves, batch_size : int
        As :func:`agents.oracle.oracle_search`.
    executor : tbi_env.executor.Executor, optional
        Where the scenarios run (left open); default the one of ``ray_address`` and ``n_workers``.
    ray_address : str, optional
        Run the scenarios on a Ray cluster (:func:`tbi_env.executor.make_executor`: ``"local"`` for one
        started for the job with ``n_workers`` CPUs, ``"auto"`` or ``"host:port"`` for a running one);
        None (default): a local process pool of ``n_workers``. The dataset is the same, bit for bit.
    resume : bool
        Reuse the finished scenarios of an interrupted run with the same arguments (``out`` with
        ``.parts``); False starts anew.
    progress : bool
        A progress bar (scenarios done / total).
    command : str, optional
        The generating command line for the sidecar (default: this process's ``sys.argv``).

    Returns
    -------
    Path
        ``out``.
    """
    import tbi_env
    from agents.evaluation import make_eval_env
    from agents.model_files import atomic_write_text
    from agents.registry import env_fingerprint, ranges_text
    from tbi_env.envs import scenarios as sc
    from tbi_env.executor import check_ray_argument, fingerprint_of, make_executor

    t0 = time.perf_counter()
    if ray_address is not None and executor is not None:
        raise ValueError("give ray_address or executor, not both")
    check_ray_argument("ray_address", ray_address)
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    env_kwargs = dict(env_kwargs or {})
    if isinstance(split, bool) or split not in sc.SPLIT_SIZES:
        raise ValueError(f"split must be one of {sorted(sc.SPLIT_SIZES)}, got {split!r}")
    ks = [int(k) for k in scenarios]
    if not ks:
        raise ValueError("scenarios must not be empty")
    if len(set(ks)) != len(ks):
        raise ValueError("scenarios: an index appears twice")
    for k in ks:
        sc.check_scenario(split, k)
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or not 1 <= n_workers <= 256:
        raise ValueError(f"n_workers must be an integer in 1..256, got {n_workers!r}")
    for name, v, lo in (("max_full_solves", max_full_solves, 0), ("batch_size", batch_size, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    out = _check_out(out)
    try:
        env = make_eval_env(env_kwargs)
    except (ValueError, TypeError, KeyError, OSError) as exc:
        kind = TypeError if isinstance(exc, TypeError) else ValueError
        raise kind(f"env_kwargs {env_kwargs}: {exc}") from None
    try:
        n_choices = O.n_choices_of(env)
        actions = O.all_actions(int(env.unwrapped.n_bands), n_choices)
        term_names = tuple(env.unwrapped.reward_terms)
        n_obs = int(env.observation_space.shape[0])
        scenario_set_version = int(env.unwrapped.scenario_set_version)
    finally:
        env.close()
    settings = {
        "format_version": FORMAT_VERSION,
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs,
        "env_fingerprint": env_fingerprint(),
        "scenario_set_version": scenario_set_version,
        "oracle_version": O.ORACLE_VERSION,
        "split": split,
        "max_full_solves": int(max_full_solves),
        "batch_size": int(batch_size),
    }
    fp = fingerprint_of(settings)
    parts = out.with_suffix(".parts")
    done: dict[int, dict[str, Any]] = {}
    if parts.is_dir():
        stamp = parts / "fingerprint.json"
        same = stamp.is_file() and json.loads(stamp.read_text()).get("fingerprint") == fp
        if resume and same:
            for k in ks:
                f = parts / f"{k}.npz"
                if f.is_file():
                    try:
                        with np.load(f, allow_pickle=False) as z:
                            done[k] = {n: z[n] for n in _PER_SCENARIO}
                    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                        f.unlink()  # a part cut short: computed again
        else:
            shutil.rmtree(parts)
    parts.mkdir(parents=True, exist_ok=True)
    (parts / "fingerprint.json").write_text(json.dumps({"fingerprint": fp, "settings": settings}))
    cmd = command if command is not None else " ".join(["python -m agents.full_feedback", *sys.argv[1:]])
    # Each invocation that computes scenarios keeps its own record, ``run-<i>.json``, rewritten after every
    # scenario it keeps: a run that is killed (SIGKILL, the machine going away) still leaves what it computed
    # and how long it had run by then. ``runs.jsonl`` is the older format (written only on a clean exit).
    earlier: list[dict[str, Any]] = []
    legacy = parts / "runs.jsonl"
    records = sorted((int(f.stem.split("-")[1]), f) for f in parts.glob("run-*.json"))  # (i, path)
    if done:
        if legacy.is_file():
            earlier = [json.loads(x) for x in legacy.read_text().splitlines() if x.strip()]
        for _, f in records:
            try:
                earlier.append(json.loads(f.read_text()))
            except (OSError, ValueError):
                pass  # cut short while it was written: that run goes unrecorded
    n_resumed = len(done)
    # scenarios in the parts that no record accounts for (computed by runs that left none)
    n_unrecorded = max(0, n_resumed - sum(int(r["n_scenarios_computed"]) for r in earlier))
    run_file = parts / f"run-{1 + (records[-1][0] if records else 0)}.json"

    ran_on: dict[str, Any] = {}  # the executor's description, once it exists

    def this_run(n_computed: int) -> dict[str, Any]:  # one entry of the sidecar's "runs"
        entry = {"command": cmd, "n_scenarios_computed": n_computed, "wall_time_s": time.perf_counter() - t0}
        return entry | ({"executor": dict(ran_on)} if ran_on else {})

    if log is not None and done:
        log(f"full feedback: resuming, {len(done)} of {len(ks)} scenarios already done")

    def keep(k: int, res: Mapping[str, Any]) -> None:
        arrs = {n: np.asarray(res[n], dtype=_DTYPES[n]) for n in _PER_SCENARIO}
        if arrs["rewards"].shape != (actions.shape[0],) or arrs["obs"].shape != (n_obs,):
            raise RuntimeError(f"scenario {k}: feedback of unexpected shape")
        tmp = parts / f"{k}.tmp.npz"
        np.savez(tmp, **arrs)
        tmp.replace(parts / f"{k}.npz")
        done[k] = arrs

    todo = {f"{split}|{k}": (env_kwargs, split, k, int(max_full_solves), int(batch_size)) for k in ks}
    todo = {tid: p for tid, p in todo.items() if p[2] not in done}
    if todo:
        own = executor is None
        ex = make_executor(ray_address, n_workers) if own else executor
        ran_on.update(ex.describe())
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(ks), initial=len(ks) - len(todo), desc="full feedback", unit="scenario")
        n_new = 0
        try:
            for tid, res in ex.map(_feedback_task, todo):
                keep(int(tid.rsplit("|", 1)[1]), res)
                n_new += 1
                atomic_write_text(run_file, json.dumps(this_run(n_new)) + "\n")
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            if own:
                ex.close()
    runs = [*earlier, this_run(len(ks) - n_resumed)]
    arrays: dict[str, np.ndarray] = {}
    for name in ARRAYS:
        if name == "actions":
            arrays[name] = actions
        elif name == "term_names":
            arrays[name] = np.asarray(term_names, dtype=str)
        elif name == "scenarios":
            arrays[name] = np.asarray(ks, dtype=np.int64)
        elif name == "split":
            arrays[name] = np.asarray(split, dtype=str)
        else:
            arrays[name] = np.stack([done[k][name] for k in ks]).astype(_DTYPES[name], copy=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_npz(out, arrays)
    known = arrays["exact"] | arrays["full_solved"]
    meta = {
        "format": "tbi-env full-feedback dataset",
        **settings,
        "tbi_env_version": tbi_env.__version__,
        "command": cmd,
        "file": out.name,
        "sha256": _sha256(out),
        "scenarios": ranges_text(ks),
        "n_scenarios": len(ks),
        "n_actions": int(actions.shape[0]),
        "n_bands": int(actions.shape[1]),
        "n_choices": int(n_choices),
        "term_names": list(term_names),
        "arrays": ARRAYS,
        "stats": {
            "n_proven": int(arrays["proven"].sum()),
            "n_fallback": int(arrays["fallback"].sum()),
            "known_fraction": float(known.mean()),
            "exact_fraction": float(arrays["exact"].mean()),
            "full_solves_mean": float(arrays["n_full_solves"].mean()),
            "best_reward_mean": float(arrays["best_reward"].mean()),
        },
        "wall_time_s": round(time.perf_counter() - t0, 1),
        # every invocation that computed scenarios of this file (a resumed run lists the interrupted ones)
        "runs": [{**r, "wall_time_s": round(float(r["wall_time_s"]), 1)} for r in runs],
        "wall_time_s_all_runs": round(sum(float(r["wall_time_s"]) for r in runs), 1),
        # scenarios whose run left no record (killed before runs kept one): their time is not in the sum above
        "n_scenarios_unrecorded": n_unrecorded,
    }
    atomic_write_text(sidecar_path(out), json.dumps(meta, indent=1) + "\n")
    shutil.rmtree(parts, ignore_errors=True)
    return out


@dataclass(frozen=True, kw_only=True, eq=False)
class FullFeedbackDataset:
    """A dataset file read by :func:`load_dataset`: its arrays (:data:`ARRAYS`) and its sidecar (``meta``)."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terms: np.ndarray
    term_names: tuple[str, ...]
    exact: np.ndarray
    full_solved: np.ndarray
    upper_bound: np.ndarray
    lost_off_bridge: np.ndarray
    scenarios: np.ndarray
    best_index: np.ndarray
    best_reward: np.ndarray
    proven: np.ndarray
    n_full_solves: np.ndarray
    fallback: np.ndarray
    split: str
    meta: dict

    @property
    def n_scenarios(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def known(self) -> np.ndarray:
        """(n_s, n_a) bool: exact or fully solved."""
        return self.exact | self.full_solved

    def subset(self, rows) -> FullFeedbackDataset:
        """The dataset restricted to scenario rows ``rows`` (an index array or a boolean mask)."""
        rows = np.asarray(rows)
        kw = {
            n: getattr(self, n)[rows] if n in _PER_SCENARIO or n == "scenarios" else getattr(self, n)
            for n in ARRAYS
        }
        return FullFeedbackDataset(**kw, meta=dict(self.meta))


def load_dataset(path, *, verify: bool = True) -> FullFeedbackDataset:
    """Read a dataset written by :func:`generate_dataset`.

    Parameters
    ----------
    path : path
        The ``.npz`` file; its sidecar (``.json``) must sit next to it.
    verify : bool
        Check the file's sha256 against the sidecar's (ValueError on a mismatch: a changed or corrupted
        file).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"dataset {str(path)!r} is not a file")
    side = sidecar_path(path)
    if not side.is_file():
        raise ValueError(f"dataset {str(path)!r} has no sidecar {str(side)!r}")
    try:
        meta = json.loads(side.read_text())
    except ValueError as exc:
        raise ValueError(f"sidecar {str(side)!r} is not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        version = meta.get("format_version") if isinstance(meta, dict) else None
        raise ValueError(f"sidecar {str(side)!r}: format_version {version!r} is not {FORMAT_VERSION}")
    if verify:
        got = _sha256(path)
        if got != meta.get("sha256"):
            raise ValueError(
                f"dataset {str(path)!r}: sha256 {got[:16]}... does not match the sidecar's "
                f"{str(meta.get('sha256'))[:16]}... (the file was changed or is corrupted)"
            )
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [n for n in ARRAYS if n not in z.files]
            if missing:
                raise ValueError(f"dataset {str(path)!r} lacks the arrays {missing}")
            arrs = {n: z[n] for n in ARRAYS}
    except (OSError, zipfile.BadZipFile) as exc:
        raise ValueError(f"dataset {str(path)!r} cannot be read ({exc})") from None
    arrs["term_names"] = tuple(str(x) for x in arrs["term_names"])
    arrs["split"] = str(arrs["split"])
    return FullFeedbackDataset(**arrs, meta=meta)


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from agents.registry import json_object
    from tbi_env.executor import add_ray_argument

    p = argparse.ArgumentParser(
        prog="python -m agents.full_feedback",
        description="Full-feedback dataset: the reward of every action on scenarios of a split "
        "(the oracle's search), into one .npz with a JSON sidecar.",
    )
    p.add_argument("--split", default="train", choices=("train", "validation", "test"))
    p.add_argument("--scenarios", required=True, help='scenario indices, e.g. "0-499" or "0,3,7"')
    p.add_argument("--out", type=Path, required=True, help="the .npz file (sidecar: the same name, .json)")
    p.add_argument("--n-workers", type=int, default=2, help="worker processes (1..256)")
    add_ray_argument(p)
    p.add_argument(
        "--env-kwargs",
        type=json_object,
        default=None,
        help='JSON dict of env kwargs, e.g. \'{"model": "small"}\'',
    )
    p.add_argument("--max-full-solves", type=int, default=64, help="the oracle's cap on full solves")
    p.add_argument("--batch-size", type=int, default=8, help="full solves per batch of the oracle's search")
    p.add_argument("--no-resume", action="store_true", help="ignore the finished scenarios of an earlier run")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv=None) -> int:
    from agents.evaluation import set_single_thread
    from agents.registry import parse_scenarios
    from tbi_env.envs import scenarios as sc
    from tbi_env.executor import check_ray_argument

    args = build_parser().parse_args(argv)
    try:
        ks = parse_scenarios(args.scenarios, name="--scenarios", n_max=sc.n_scenarios(args.split))
        if not 1 <= args.n_workers <= 256:
            raise ValueError(f"--n-workers must be in 1..256, got {args.n_workers}")
        if args.max_full_solves < 0:
            raise ValueError(f"--max-full-solves must be >= 0, got {args.max_full_solves}")
        if args.batch_size < 1:
            raise ValueError(f"--batch-size must be >= 1, got {args.batch_size}")
        check_ray_argument("--ray", args.ray)
        _check_out(args.out)
        set_single_thread()
        argv_used = sys.argv[1:] if argv is None else list(argv)
        out = generate_dataset(
            ks,
            out=args.out,
            split=args.split,
            env_kwargs=args.env_kwargs,
            n_workers=args.n_workers,
            max_full_solves=args.max_full_solves,
            batch_size=args.batch_size,
            ray_address=args.ray,
            resume=not args.no_resume,
            progress=not args.no_progress,
            command=" ".join(["python -m agents.full_feedback", *argv_used]),
            log=lambda m: print(m, file=sys.stderr),
        )
    except (ValueError, TypeError, OSError) as exc:
        print(f"agents.full_feedback: error: {exc}", file=sys.stderr)
        return 2
    meta = json.loads(sidecar_path(out).read_text())
    st = meta["stats"]
    print(
        f"{meta['n_scenarios']} {meta['split']} scenarios x {meta['n_actions']} actions -> {out} "
        f"(sha256 {meta['sha256'][:12]}); known rewards {100 * st['known_fraction']:.1f} %, proven "
        f"{st['n_proven']}/{meta['n_scenarios']}, {meta['wall_time_s']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
