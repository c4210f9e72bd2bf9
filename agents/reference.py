"""Reference results: the shipped baselines and the oracle, evaluated once on the test split and committed.

Why
---
Scenario difficulty varies far more than the differences between policies (do-nothing returns range from 0
to about -30 on the test split), so a benchmark needs **many** test scenarios before the marginal 95 % CIs
of two policies can separate: about +-0.8 on a mean return with 200 scenarios, +-0.25 with 2 000. Evaluating
every baseline on 2 000 scenarios costs ~10 000 passages (~45 min on one core) and the oracle ~10 s per
scenario, so — as grid2op and IMP-MARL do with their heuristics — the baselines' per-episode results are
computed once, committed in ``agents/results/`` and reused by :mod:`agents.benchmark`; only the policies
under test (saved PPO models) are evaluated live.

Trust, not assumption
---------------------
A reference set is used only when

1. it was computed for the same environment arguments (``env_kwargs``), split and scenario-set version
   (part of the file name and of its metadata);
2. each policy's current definition equals the stored one (``describe()``: thresholds, methods, seeds; for
   the tuned threshold policy the grid and the number of training scenarios; for the oracle its search
   version and full-solve budget); a policy whose definition changed is evaluated live; and
3. a **spot check** passes: a few stored episodes of every policy (the first scenario, and the first one
   with a wheel jump, i.e. both contact paths of the solver) are re-run live through ``env.step`` and must
   reproduce the stored record — actions identical, returns and peaks to ``rtol = 1e-9``
   (:func:`spot_check`). Baselines are re-run as policies; the oracle's stored action is replayed (its
   search is tested separately). Any physics, environment or policy change that alters results fails it,
   and the benchmark then evaluates everything live (with a warning).

``tests/agents/test_reference.py`` runs a larger spot check in CI, so a stale reference set cannot land.

Files
-----
``agents/results/<split>_v<scenario set>_<key>.csv.gz`` — per-episode records (the benchmark's CSV
columns); ``<same stem>.json`` — metadata: env kwargs, policies' definitions, the grid-search result,
the oracle's per-scenario search statistics, and how, when and on what the set was computed.

Regenerate (or extend) with::

    python -m agents.reference --scenarios 0-1999 --oracle-scenarios 0-199 --n-workers 2
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation import (
    EpisodeRecord,
    evaluate_many,
    evaluate_policies,
    make_eval_env,
    read_csv,
    write_csv,
)
from agents.model_files import atomic_write_text
from agents.registry import (
    BUILTIN_POLICIES,
    DEFAULT_GRID_SCENARIOS,
    build_policies,
    canonical_kwargs,
    default_policies,
    env_fingerprint,
    fit_dir,
    fitted_policies_for,
    json_object,
    load_fitted,
    parse_scenarios,
    ranges_text,
    read_fitted,
    scenario_set_version,
)

__all__ = [
    "REFERENCE_DIR",
    "REFERENCE_POLICIES",
    "REFERENCE_VERSION",
    "ReferenceSet",
    "ReplayPolicy",
    "compare_records",
    "live_policies",
    "load_reference",
    "policy_definitions",
    "reference_stem",
    "spot_check",
    "write_reference",
]

REFERENCE_VERSION = 1
"""Version of the reference-set file format."""

REFERENCE_DIR = Path(__file__).resolve().parent / "results"
"""Where the committed reference sets live."""

REFERENCE_POLICIES = BUILTIN_POLICIES
"""Policies a reference set may hold (the benchmark's built-in ones)."""

RTOL = 1e-9
"""Relative tolerance of the spot check on returns, reward terms and peaks (rounding of the solver)."""

_FLOAT_FIELDS = tuple(f.name for f in fields(EpisodeRecord) if f.type == "float")
_EXACT_FIELDS = (
    "split",
    "scenario",
    "n_passages",
    "carbody_exceedances",
    "unloading_exceedances",
    "wheel_jumps",
    "actions",
)


def _same_set(meta: Mapping[str, Any], env_kwargs: Mapping[str, Any] | None, split: str) -> bool:
    """Whether metadata (of a reference set or a benchmark run) is for these env kwargs and split and the
    current scenario-set version of their env."""
    return (
        canonical_kwargs(meta.get("env_kwargs")) == canonical_kwargs(env_kwargs)
        and meta.get("split") == split
        and int(meta.get("scenario_set_version", -1)) == scenario_set_version(env_kwargs)
    )


def reference_stem(env_kwargs: Mapping[str, Any] | None = None, split: str = "test") -> str:
    """File stem of the reference set of ``(env_kwargs, split)`` for the current scenario-set version of
    their env (:func:`agents.registry.scenario_set_version`)."""
    from tbi_env.envs import scenarios as sc

    sc.n_scenarios(split)  # validates the split
    key = hashlib.sha256(canonical_kwargs(env_kwargs).encode()).hexdigest()[:10]
    return f"{split}_v{scenario_set_version(env_kwargs)}_{key}"


def _json_safe(x):
    """``x`` with every non-finite float as the string ``"inf"``, ``"-inf"`` or ``"nan"`` (strict JSON)."""
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, Mapping):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def policy_definitions(
    env_kwargs: Mapping[str, Any] | None = None, *, grid_scenarios: int | None = None
) -> dict[str, dict[str, Any]]:
    """The current definitions of the reference policies (compared with the stored ones).

    ``threshold-tuned`` is defined by its grid and its training scenarios (the result of the search is data,
    stored in the set and re-checked by the spot check); the oracle by its search version and full-solve
    budget.
    """
    from agents import baselines as B
    from agents import grid_search as G
    from agents.oracle import ORACLE_VERSION, OraclePolicy

    env = make_eval_env(env_kwargs)
    try:
        base = B.baselines_from_env(env, B.BASELINE_NAMES)
        methods = B.ObservationLayout.from_env(env).methods
        fitted = {n: load_fitted(n, env_kwargs, env=env) for n in fitted_policies_for(env_kwargs)}
    finally:
        env.close()
    out = {n: p.describe() for n, p in base.items()}
    for n, pol in fitted.items():  # defined by its parameters and the dataset it was fitted on
        sha = ((read_fitted(n, directory=fit_dir(env_kwargs)) or {}).get("dataset") or {}).get("sha256")
        out[n] = _json_safe(pol.describe()) | {"dataset_sha256": sha}
    n_grid = DEFAULT_GRID_SCENARIOS if grid_scenarios is None else int(grid_scenarios)
    # the grid the search uses for this env's methods (the v0 DEFAULT_GRID for the default env)
    grid = {k: [("inf" if math.isinf(v) else v) for v in vals] for k, vals in G.default_grid(methods).items()}
    out["threshold-tuned"] = {
        "name": "threshold-tuned",
        "grid": grid,
        "train_scenarios": n_grid,
        "base": out.get("threshold"),
    }
    out["oracle"] = {
        "name": "oracle",
        "oracle_version": ORACLE_VERSION,
        "max_full_solves": OraclePolicy().max_full_solves,
    }
    return out


@dataclass(frozen=True, kw_only=True, eq=False)
class ReferenceSet:
    """A loaded reference set.

    Attributes
    ----------
    records : dict
        ``{policy: {scenario: EpisodeRecord}}``.
    meta : dict
        The JSON metadata (``env_kwargs``, ``split``, ``scenario_set_version``, ``policies``, ``grid_search``,
        ``oracle_results``, ``generated``).
    path : Path or None
        The CSV file it was read from.
    """

    records: dict[str, dict[int, EpisodeRecord]]
    meta: dict[str, Any]
    path: Path | None = None

    @property
    def policies(self) -> list[str]:
        return list(self.records)

    def scenarios(self, policy: str) -> list[int]:
        """Scenarios stored for ``policy`` (sorted)."""
        return sorted(self.records.get(policy, {}))

    def split_records(self, policy: str, scenarios: Sequence[int]) -> tuple[list[EpisodeRecord], list[int]]:
        """``(stored records, missing scenarios)`` of ``policy`` over ``scenarios`` (in that order)."""
        d = self.records.get(policy, {})
        have = [d[int(k)] for k in scenarios if int(k) in d]
        missing = [int(k) for k in scenarios if int(k) not in d]
        return have, missing


def load_reference(
    env_kwargs: Mapping[str, Any] | None = None, split: str = "test", directory=None
) -> ReferenceSet | None:
    """The reference set of ``(env_kwargs, split)``, or ``None`` when there is none.

    Raises ``ValueError`` when the files exist but disagree with their name (env kwargs, split, version).
    """
    d = REFERENCE_DIR if directory is None else Path(directory)
    stem = reference_stem(env_kwargs, split)
    csv_path, meta_path = d / f"{stem}.csv.gz", d / f"{stem}.json"
    if not (csv_path.is_file() and meta_path.is_file()):
        return None
    meta = json.loads(meta_path.read_text())
    if int(meta.get("reference_version", -1)) != REFERENCE_VERSION:
        raise ValueError(
            f"{meta_path}: reference_version {meta.get('reference_version')!r}, expected {REFERENCE_VERSION}"
        )
    if not _same_set(meta, env_kwargs, split):
        raise ValueError(
            f"{meta_path}: metadata (env_kwargs, split, scenario_set_version) does not match its name"
        )
    records: dict[str, dict[int, EpisodeRecord]] = {}
    for r in read_csv(csv_path):
        if r.split != split:
            raise ValueError(f"{csv_path}: a record of split {r.split!r} in the {split!r} set")
        bucket = records.setdefault(r.policy, {})
        if r.scenario in bucket:
            raise ValueError(f"{csv_path}: policy {r.policy!r} has scenario {r.scenario} twice")
        bucket[r.scenario] = r
    return ReferenceSet(records=records, meta=meta, path=csv_path)


def write_reference(
    records: Sequence[EpisodeRecord],
    *,
    env_kwargs: Mapping[str, Any] | None,
    split: str,
    policies: Mapping[str, Mapping[str, Any]],
    grid_search: Mapping[str, Any] | None = None,
    oracle_results: Mapping[int, Mapping[str, Any]] | None = None,
    generated: Mapping[str, Any] | None = None,
    directory=None,
) -> Path:
    """Write a reference set (CSV.gz + JSON); returns the CSV path. Records are sorted by policy, scenario."""

    d = REFERENCE_DIR if directory is None else Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    stem = reference_stem(env_kwargs, split)
    order = {p: i for i, p in enumerate(REFERENCE_POLICIES)}
    unknown = {r.policy for r in records} - set(order)
    if unknown:
        raise ValueError(
            f"records: policies {sorted(unknown)} are not reference policies {REFERENCE_POLICIES}"
        )
    recs = sorted(records, key=lambda r: (order[r.policy], r.scenario))
    csv_path = d / f"{stem}.csv.gz"
    write_csv(recs, d / f".{stem}.tmp.csv.gz").replace(csv_path)  # atomic: never a half-written set
    meta = {
        "reference_version": REFERENCE_VERSION,
        "env_id": "tbi_env/TrackMaintenance-v0",
        "env_kwargs": dict(env_kwargs or {}),
        "split": split,
        "scenario_set_version": scenario_set_version(env_kwargs),
        "scenarios": {
            p: ranges_text(sorted({r.scenario for r in recs if r.policy == p}))
            for p in order
            if any(r.policy == p for r in recs)
        },
        "policies": {p: dict(policies[p]) for p in order if p in policies},
        "grid_search": None if grid_search is None else dict(grid_search),
        "oracle_results": {str(int(k)): dict(v) for k, v in sorted((oracle_results or {}).items())},
        "generated": dict(generated or {}),
    }
    atomic_write_text(d / f"{stem}.json", json.dumps(meta, indent=1, default=str) + "\n")
    return csv_path


_ranges = ranges_text  # the older name


class ReplayPolicy:
    """Replays stored actions: ``{scenario: "digits;digits"}`` (one digit string per passage).

    Used to re-run the oracle's stored choices through ``env.step`` without re-running its search.
    """

    def __init__(self, actions: Mapping[int, str], name: str = "replay"):
        self.actions = {int(k): str(v) for k, v in actions.items()}
        self.name = name
        self._queue: list[np.ndarray] = []

    def observe_env(self, env) -> None:
        u = env.unwrapped
        sid = u.scenario_id
        k = int(sid.index if hasattr(sid, "index") else dict(sid)["index"])
        p = int(getattr(u, "passage", 0) or 0)
        if k not in self.actions:
            raise ValueError(f"ReplayPolicy: no stored action for scenario {k}")
        steps = self.actions[k].split(";")
        self._queue = [np.array([int(c) for c in steps[p]], dtype=np.int64)]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if not self._queue:
            raise RuntimeError("ReplayPolicy.predict needs observe_env(env) first")
        return self._queue.pop(0), state

    def describe(self) -> dict:
        return {"name": self.name, "n": len(self.actions)}


def compare_records(stored: EpisodeRecord, live: EpisodeRecord, rtol: float = RTOL) -> list[str]:
    """Differences between a stored and a live record (empty when they agree)."""
    bad = []
    for f in _EXACT_FIELDS:
        if getattr(stored, f) != getattr(live, f):
            bad.append(f"{f}: stored {getattr(stored, f)!r}, live {getattr(live, f)!r}")
    for f in _FLOAT_FIELDS:
        a, b = float(getattr(stored, f)), float(getattr(live, f))
        if not (a == b or abs(a - b) <= rtol * max(abs(a), abs(b), 1e-12)):
            bad.append(f"{f}: stored {a!r}, live {b!r} (rtol {rtol:g})")
    return bad


def spot_check_scenarios(
    ref: ReferenceSet, policy: str, n_per_policy: int = 2, among: Sequence[int] | None = None
) -> list[int]:
    """The scenarios the spot check re-runs for ``policy``: the first ones stored (within ``among``), with
    the first one with a wheel jump (the solver's contact-loss path) among them when there is one."""
    ks = ref.scenarios(policy)
    if among is not None:
        allowed = {int(k) for k in among}
        ks = [k for k in ks if k in allowed]
    if not ks:
        return []
    jumps = [k for k in ks if ref.records[policy][k].wheel_jumps > 0]
    picked = ks[: max(1, n_per_policy - (1 if jumps else 0))]
    if jumps and jumps[0] not in picked:
        picked.append(jumps[0])
    extra = [k for k in ks if k not in picked][: max(0, n_per_policy - len(picked))]
    return sorted(picked + extra)


def spot_check(
    ref: ReferenceSet,
    live_policies: Mapping[str, Any],
    *,
    n_per_policy: int = 2,
    among: Sequence[int] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    n_workers: int = 1,
) -> list[str]:
    """Re-run a few stored episodes of each policy live; return the problems (empty: the set reproduces).

    ``live_policies`` maps policy names to policy objects; the oracle (if stored) is replayed from its stored
    actions and need not be given.
    """
    split = ref.meta["split"]
    pols: dict[str, Any] = {}
    picks: dict[str, list[int]] = {}
    for name in ref.policies:
        ks = spot_check_scenarios(ref, name, n_per_policy, among)
        if not ks:
            continue
        if name == "oracle":
            pols[name] = ReplayPolicy({k: ref.records[name][k].actions for k in ks}, name="oracle")
        elif name in live_policies:
            pols[name] = live_policies[name]
        else:
            continue
        picks[name] = ks
    problems = []
    for name, ks in picks.items():
        recs = evaluate_policies(
            {name: pols[name]}, ks, split=split, env_kwargs=env_kwargs, n_workers=n_workers
        )
        for live in recs:
            diff = compare_records(ref.records[name][live.scenario], live)
            if diff:
                problems.append(f"{name} on {split} scenario {live.scenario}: " + "; ".join(diff))
    return problems


def live_policies(ref: ReferenceSet | None, env_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The reference policies as live policy objects, for the spot check: the baselines as configured from
    the env, and ``threshold-tuned`` from the set's stored grid-search result (when it has one)."""
    from agents import baselines as B
    from agents import grid_search as G

    env = make_eval_env(env_kwargs)
    try:
        out: dict[str, Any] = dict(B.baselines_from_env(env, B.BASELINE_NAMES))
        d = B.env_policy_defaults(env)
        out.update({n: load_fitted(n, env_kwargs, env=env) for n in fitted_policies_for(env_kwargs)})
    finally:
        env.close()
    grid = None if ref is None else ref.meta.get("grid_search")
    if grid:
        res = G.GridResult.from_json(
            {**grid, "table": grid.get("table") if isinstance(grid.get("table"), list) else []}
        )
        out["threshold-tuned"] = G.threshold_policy_from_params(
            d["layout"], d["limits_mm"], d["methods"], res.best_params, name="threshold-tuned"
        )
    return out


# --------------------------------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------------------------------
def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() or None
    except Exception:  # pragma: no cover - no git
        return None


def _generated_meta(wall_s: float, n_workers: int) -> dict[str, Any]:
    return {
        "utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "env_source_fingerprint": env_fingerprint(),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "wall_time_s": round(wall_s, 1),
        "n_workers": n_workers,
    }


def generate(
    *,
    scenarios: Sequence[int],
    oracle_scenarios: Sequence[int],
    policies: Sequence[str] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    split: str = "test",
    n_workers: int = 2,
    grid_scenarios: int | None = None,
    cache_dir="runs/cache",
    directory=None,
    log=print,
    ray_address: str | None = None,
    executor=None,
    progress: bool = True,
) -> Path:
    """Compute (or extend) the reference set: missing episodes are evaluated, stored ones kept.

    A stored policy whose definition differs from the current one is recomputed from scratch. Without a
    ``cache_dir`` the oracle works in a temporary folder that is removed at the end.

    The episodes (and the grid search) run on ``executor``, or on the one of ``ray_address`` and
    ``n_workers`` (:func:`tbi_env.executor.make_executor`: the local process pool by default, a Ray
    cluster with ``"local"``, ``"auto"`` or ``"host:port"``); the records are identical either way. With a
    ``cache_dir`` every episode is journalled there as it completes
    (``reference_<stem>.journal.jsonl``, removed once the set is written), so an interrupted generation
    started again with the same arguments evaluates only what had not finished.
    """
    import contextlib
    import tempfile

    from tbi_env.executor import check_ray_argument, make_executor

    if ray_address is not None and executor is not None:
        raise ValueError("give ray_address or executor, not both")
    check_ray_argument("ray_address", ray_address)
    own = executor is None
    ex = make_executor(ray_address, int(n_workers)) if own else executor
    with (
        ex if own else contextlib.nullcontext(),
        tempfile.TemporaryDirectory(prefix="tbi-reference-") as scratch,
    ):
        return _generate(
            scenarios=scenarios,
            oracle_scenarios=oracle_scenarios,
            policies=policies,
            env_kwargs=env_kwargs,
            split=split,
            n_workers=n_workers,
            grid_scenarios=grid_scenarios,
            cache_dir=cache_dir,
            directory=directory,
            log=log,
            scratch_dir=Path(scratch),
            executor=ex,
            progress=progress,
        )


def _check_kept_records_reproduce(ref: ReferenceSet, kept, env_kwargs, log) -> None:
    """Before extending a set made from other env sources (``generated.env_source_fingerprint``), re-run
    one stored episode of each kept policy; raise ``ValueError`` if any no longer reproduces (a change of the
    env's defaults would otherwise leave stale records beside new ones)."""
    if not kept:
        return
    made = (ref.meta.get("generated") or {}).get("env_source_fingerprint")
    if made == env_fingerprint():
        return
    log(f"reference: the env's sources changed since the set was made ({made}); spot-checking it")
    keep = {r.policy for r in kept}
    sub = replace(ref, records={p: v for p, v in ref.records.items() if p in keep})
    problems = spot_check(sub, live_policies(sub, env_kwargs), n_per_policy=1, env_kwargs=env_kwargs)
    if problems:
        more = f"; and {len(problems) - 1} more" if len(problems) > 1 else ""
        name = ref.path.name if ref.path is not None else "set"
        raise ValueError(
            f"reference: the stored {name} no longer reproduces ({problems[0]}{more}); "
            "remove its files to regenerate it"
        )


def _generate(
    *,
    scenarios,
    oracle_scenarios,
    policies,
    env_kwargs,
    split,
    n_workers,
    grid_scenarios,
    cache_dir,
    directory,
    log,
    scratch_dir: Path,
    executor,
    progress: bool,
) -> Path:
    t0 = time.perf_counter()
    if policies is None:
        policies = default_policies(env_kwargs)
    n_grid = DEFAULT_GRID_SCENARIOS if grid_scenarios is None else int(grid_scenarios)
    defs = policy_definitions(env_kwargs, grid_scenarios=n_grid)
    ref = load_reference(env_kwargs, split, directory)
    kept: list[EpisodeRecord] = []
    oracle_results: dict[int, dict] = {}
    grid = None
    if ref is not None:
        for p in ref.policies:
            if ref.meta.get("policies", {}).get(p) == defs.get(p):
                kept.extend(ref.records[p].values())
            else:
                log(f"reference: the definition of {p!r} changed; recomputing it")
        oracle_results = {int(k): v for k, v in (ref.meta.get("oracle_results") or {}).items()}
        grid = ref.meta.get("grid_search")
        _check_kept_records_reproduce(ref, kept, env_kwargs, log)
    have = {(r.policy, r.scenario) for r in kept}
    todo: dict[str, list[int]] = {}
    for p in policies:
        ks = oracle_scenarios if p == "oracle" else scenarios
        miss = [int(k) for k in ks if (p, int(k)) not in have]
        if miss:
            todo[p] = miss
    if todo:
        pols, info = build_policies(
            list(todo),
            env_kwargs=env_kwargs,
            grid_scenarios=n_grid,
            cache_dir=cache_dir,
            n_workers=n_workers,
            log=log,
            scratch_dir=scratch_dir,
            executor=executor,
        )
        if "grid_search" in info:
            if grid is not None and grid.get("best_params") != info["grid_search"].get("best_params"):
                raise ValueError(
                    "reference: the grid search now finds other parameters than the stored ones; "
                    "regenerate the threshold-tuned records from scratch (delete them)"
                )
            grid = info["grid_search"]
        for p, ks in todo.items():
            log(f"reference: evaluating {p} on {len(ks)} {split} scenarios ...")
        journal = None
        if cache_dir is not None:
            journal = Path(cache_dir) / f"reference_{reference_stem(env_kwargs, split)}.journal.jsonl"
        live = evaluate_many(
            {p: (pols[p], ks) for p, ks in todo.items()},
            split=split,
            env_kwargs=env_kwargs,
            progress=progress,
            executor=executor,
            journal=journal,
        )
        for p, ks in todo.items():
            kept.extend(live[p])
            if p == "oracle":
                oracle_results.update(pols[p].cached_results(pols[p].cache_dir, split, ks))
    else:
        journal = None
    path = write_reference(
        kept,
        env_kwargs=env_kwargs,
        split=split,
        policies=defs,
        grid_search=grid,
        oracle_results=oracle_results,
        generated=_generated_meta(time.perf_counter() - t0, n_workers) | {"executor": executor.describe()},
        directory=directory,
    )
    if journal is not None:
        journal.unlink(missing_ok=True)  # the set is written: nothing left to resume
    return path


def import_runs(
    run_dirs: Sequence[str | os.PathLike],
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    split: str = "test",
    oracle_dirs: Sequence[str | os.PathLike] = (),
    directory=None,
    log=print,
) -> Path:
    """Add the episodes of finished benchmark runs (their ``episodes.csv`` and ``summary.json``) to the set.

    Only runs of the same env kwargs, split and scenario-set version, whose policies' definitions equal the
    current ones, are accepted; the oracle's search statistics are read from ``oracle_dirs`` (its result
    folders). Records already stored are kept (an imported duplicate must be identical).
    """
    from agents.oracle import OraclePolicy

    defs = policy_definitions(env_kwargs)
    ref = load_reference(env_kwargs, split, directory)
    recs: dict[tuple[str, int], EpisodeRecord] = {}
    oracle_results: dict[int, dict] = {}
    grid = None
    if ref is not None:
        for p in ref.policies:
            for r in ref.records[p].values():
                recs[(p, r.scenario)] = r
        oracle_results = {int(k): v for k, v in (ref.meta.get("oracle_results") or {}).items()}
        grid = ref.meta.get("grid_search")
    runs_meta = []
    for d in run_dirs:
        d = Path(d)
        summary = json.loads((d / "summary.json").read_text())
        m = summary["meta"]
        runs_meta.append(
            {
                k: m.get(k)
                for k in (
                    "scenarios",
                    "started_utc",
                    "wall_time_s",
                    "env_source_fingerprint",
                    "machine",
                    "n_workers",
                )
            }
            | {"policies": sorted(m["policies"])}
        )
        if isinstance(runs_meta[-1]["scenarios"], list):
            runs_meta[-1]["scenarios"] = ranges_text(sorted(int(k) for k in runs_meta[-1]["scenarios"]))
        if not _same_set(m, env_kwargs, split):
            raise ValueError(f"{d}: a run of other env kwargs, split or scenario-set version")
        g = (m.get("policy_info") or {}).get("grid_search")
        if g is not None:
            if grid is not None and grid.get("best_params") != g.get("best_params"):
                raise ValueError(
                    f"{d}: its grid search chose {g.get('best_params')}, "
                    f"the set has {grid.get('best_params')}"
                )
            grid = g
        run_recs = [r for r in read_csv(d / "episodes.csv") if r.policy in REFERENCE_POLICIES]
        for p in sorted({r.policy for r in run_recs} - {"oracle"}):
            if m["policies"].get(p, {}).get("name") != p:
                raise ValueError(f"{d}: no description of policy {p!r}")
            if p != "threshold-tuned" and json.loads(json.dumps(m["policies"][p])) != defs[p]:
                raise ValueError(f"{d}: policy {p!r} was defined differently: {m['policies'][p]}")
        for r in run_recs:
            old = recs.get((r.policy, r.scenario))
            if old is not None and compare_records(old, r):
                raise ValueError(f"{d}: {r.policy} on scenario {r.scenario} differs from the stored record")
            recs[(r.policy, r.scenario)] = r
    oracle_ks = sorted(k for (p, k) in recs if p == "oracle")
    for od in oracle_dirs:  # later folders take precedence
        oracle_results.update(OraclePolicy.cached_results(od, split, oracle_ks))
    missing = [k for (p, k) in recs if p == "oracle" and k not in oracle_results]
    if missing:
        raise ValueError(f"oracle episodes without search statistics: scenarios {missing[:10]}")
    meta = _generated_meta(0.0, 1) | {"imported_from": runs_meta}
    log(f"reference: {len(recs)} records")
    return write_reference(
        list(recs.values()),
        env_kwargs=env_kwargs,
        split=split,
        policies=defs,
        grid_search=grid,
        oracle_results=oracle_results,
        generated=meta,
        directory=directory,
    )


def main(argv=None) -> int:
    from agents.evaluation import set_single_thread
    from tbi_env.executor import add_ray_argument, check_ray_argument

    set_single_thread()
    ap = argparse.ArgumentParser(prog="python -m agents.reference", description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="0-1999", help='scenarios of the baselines, e.g. "0-1999"')
    ap.add_argument("--oracle-scenarios", default="0-199", help='scenarios of the oracle (or "none")')
    ap.add_argument(
        "--policies",
        default=None,
        help="comma-separated reference policies (default: all that exist for the env arguments)",
    )
    ap.add_argument("--env-kwargs", type=json_object, default=None, help="JSON dict of env kwargs")
    ap.add_argument("--split", default="test", choices=("test", "validation"))
    ap.add_argument("--n-workers", type=int, default=2)
    add_ray_argument(ap)
    ap.add_argument("--cache-dir", type=Path, default=Path("runs/cache"))
    ap.add_argument("--dir", type=Path, default=None, help="reference folder (default agents/results)")
    ap.add_argument(
        "--import-runs",
        type=Path,
        nargs="*",
        default=None,
        metavar="RUN_DIR",
        help="instead of evaluating: add finished benchmark runs (episodes.csv + summary.json)",
    )
    ap.add_argument(
        "--oracle-dirs",
        type=Path,
        nargs="*",
        default=(),
        metavar="DIR",
        help="with --import-runs: the oracle's result folders (its search statistics)",
    )
    args = ap.parse_args(argv)
    try:
        if args.import_runs is not None:
            path = import_runs(
                args.import_runs,
                env_kwargs=args.env_kwargs,
                split=args.split,
                oracle_dirs=args.oracle_dirs,
                directory=args.dir,
                log=lambda m: print(m, file=sys.stderr),
            )
            print(path)
            return 0
        check_ray_argument("--ray", args.ray)
        names = (
            default_policies(args.env_kwargs)
            if args.policies is None
            else [n.strip() for n in args.policies.split(",") if n.strip()]
        )
        bad = [n for n in names if n not in REFERENCE_POLICIES]
        if bad:
            raise ValueError(f"--policies: {bad} are not reference policies {REFERENCE_POLICIES}")
        from tbi_env.envs import scenarios as sc

        n_max = sc.n_scenarios(args.split)
        osc = (
            []
            if args.oracle_scenarios.strip().lower() == "none"
            else parse_scenarios(args.oracle_scenarios, name="--oracle-scenarios", n_max=n_max)
        )
        path = generate(
            scenarios=parse_scenarios(args.scenarios, name="--scenarios", n_max=n_max),
            oracle_scenarios=osc,
            policies=names,
            env_kwargs=args.env_kwargs,
            split=args.split,
            n_workers=args.n_workers,
            cache_dir=args.cache_dir,
            directory=args.dir,
            log=lambda m: print(m, file=sys.stderr),
            ray_address=args.ray,
        )
    except (ValueError, TypeError, OSError) as exc:
        print(f"agents.reference: error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
