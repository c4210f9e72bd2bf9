"""What the benchmark and the reference set share: the built-in policies, their construction, cache keys.

:mod:`agents.benchmark` and :mod:`agents.reference` both import this module (and the benchmark imports the
reference set); neither imports the other back, so there is no import cycle.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.evaluation import SB3Policy, make_eval_env

__all__ = [
    "BUILTIN_POLICIES",
    "DEFAULT_GRID_SCENARIOS",
    "FITTED_DIR",
    "FITTED_POLICIES",
    "attainable_reference",
    "DEFAULT_N_ORACLE",
    "build_policies",
    "cache_key",
    "canonical_kwargs",
    "default_policies",
    "fit_dir",
    "fitted_policies_for",
    "load_fitted",
    "env_fingerprint",
    "json_object",
    "parse_scenarios",
    "ranges_text",
    "read_fitted",
    "scenario_set_version",
]

FITTED_POLICIES = ("best-constant", "ridge-greedy", "threshold-fitted")
"""The fitted baselines shipped with the benchmark (:mod:`agents.fitted`, fitted on a full-feedback dataset
of train scenarios): ``agents/results/fitted/<name>.json``, for the env arguments their dataset was
generated with (:func:`fitted_policies_for`)."""

BUILTIN_POLICIES = (
    "do-nothing",
    "treat-everything",
    "random",
    "threshold",
    "threshold-tuned",
    *FITTED_POLICIES,
    "oracle",
)
"""The benchmark's built-in policies (the baselines, the grid-searched threshold policy, the fitted
baselines, the oracle); the policies a reference set may hold."""

FITTED_DIR = Path(__file__).resolve().parent / "results" / "fitted"
"""Where the shipped fitted baselines live: one fit per folder (one JSON per policy and the fit's
``report.json``), the default env's in this folder itself and fits of other env arguments in its subfolders
(``v1/``: ``TrackMaintenance-v1``). :func:`fit_dir` finds the one of given env arguments."""

DEFAULT_N_ORACLE = 200
"""The oracle runs on the benchmark scenarios below this index by default (~10 s of solves each)."""

DEFAULT_GRID_SCENARIOS = 16
"""Train scenarios ``0 .. N-1`` of the threshold grid search by default."""


def parse_scenarios(text: str, *, name: str = "--scenarios", n_max: int | None = None) -> list[int]:
    """Scenario indices from ``"0-39"``, ``"0,3,7"`` or ``"0-9, 20-29"`` (ranges include both ends).

    Parameters
    ----------
    text : str
        Comma-separated indices and ranges ``first-last``.
    name : str
        The option named in the error messages.
    n_max : int, optional
        Size of the split: every index must lie in ``0 .. n_max - 1`` (checked before the list is built).

    Raises
    ------
    ValueError
        For a part that is not an integer or a range of integers, an empty range, an index outside the
        split, an index given twice, or no index at all.
    """
    if not isinstance(text, str):
        raise TypeError(f"{name} must be a string such as '0-39' or '0,3,7', got {type(text).__name__}")
    spans: list[tuple[int, int]] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        a, sep, b = part.partition("-")
        try:
            lo = int(a.strip())
            hi = int(b.strip()) if sep else lo
        except ValueError:
            raise ValueError(
                f"{name}: {part!r} is not a scenario index or a range 'first-last' of non-negative integers "
                "(e.g. '0-39' or '0,3,7')"
            ) from None
        if lo > hi:
            raise ValueError(f"{name}: the range {part!r} is empty (first index above the last)")
        if n_max is not None and hi >= n_max:
            raise ValueError(f"{name}: index {hi} in {part!r} is outside the split (0-{n_max - 1})")
        spans.append((lo, hi))
    if not spans:
        raise ValueError(f"{name}: no scenario in {text!r}")
    out: list[int] = []
    seen: set[int] = set()
    for lo, hi in spans:
        for k in range(lo, hi + 1):
            if k in seen:
                raise ValueError(f"{name}: scenario {k} is given twice")
            seen.add(k)
            out.append(k)
    return out


def json_object(text: str) -> dict:
    """argparse type of ``--env-kwargs``: a JSON object (errors as ``argparse.ArgumentTypeError``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"not valid JSON ({exc.msg} at character {exc.pos}): {text!r}"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f'must be a JSON object such as \'{{"model": "small"}}\', got {text!r}'
        )
    return value


def ranges_text(ks: Sequence[int]) -> str:
    """``"0-3,7"`` for ``[0, 1, 2, 3, 7]`` (sorted; the inverse of :func:`parse_scenarios`)."""
    ks = sorted(int(k) for k in ks)
    out, i = [], 0
    while i < len(ks):
        j = i
        while j + 1 < len(ks) and ks[j + 1] == ks[j] + 1:
            j += 1
        out.append(str(ks[i]) if i == j else f"{ks[i]}-{ks[j]}")
        i = j + 1
    return ",".join(out)


def env_fingerprint() -> str:
    """Hash of the solver's and the env's sources and presets (``tbi_env/physics``, ``envs``, ``presets``).

    Part of the cache keys: any change of the physics, the env or its presets invalidates cached grid-search
    and oracle results.
    """
    import hashlib

    import tbi_env

    root = Path(tbi_env.__file__).resolve().parent
    h = hashlib.sha256()
    for sub in ("physics", "envs", "presets"):
        for f in sorted((root / sub).rglob("*")):
            if f.suffix in (".py", ".toml") and f.is_file():
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


def scenario_set_version(env_kwargs: Mapping[str, Any] | None = None) -> int:
    """The scenario-set version of the env these arguments make (``TrackMaintenanceEnv.scenario_set_version``:
    2 for v0's scenarios, 3 for v1's calibrated network); recorded in reference sets, benchmark summaries and
    full-feedback sidecars, and part of the reference sets' file names."""
    return _scenario_set_version(canonical_kwargs(env_kwargs))


@functools.lru_cache(maxsize=64)
def _scenario_set_version(canonical: str) -> int:
    env = make_eval_env(json.loads(canonical))
    try:
        return int(env.unwrapped.scenario_set_version)
    finally:
        env.close()


def cache_key(env_kwargs: Mapping[str, Any]) -> str:
    import hashlib

    from agents.oracle import ORACLE_VERSION

    blob = json.dumps(
        {
            "env_kwargs": dict(env_kwargs),
            "scenario_set": scenario_set_version(env_kwargs),
            "source": env_fingerprint(),
            "oracle": ORACLE_VERSION,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def canonical_kwargs(env_kwargs: Mapping[str, Any] | None) -> str:
    """Env kwargs as one canonical JSON text (sorted keys, no spaces): equal for equal arguments."""
    return json.dumps(dict(env_kwargs or {}), sort_keys=True, separators=(",", ":"), default=str)


def _fitted_file(name: str, directory=None) -> Path:
    return Path(FITTED_DIR if directory is None else directory) / f"{name}.json"


def read_fitted(name: str, *, directory=None) -> dict[str, Any] | None:
    """The JSON object of the shipped fitted policy ``name`` (with its ``dataset`` record), or None where
    the file is missing or is not a JSON object."""
    try:
        d = json.loads(_fitted_file(name, directory).read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _fitted_for(d: Mapping[str, Any]) -> Any:
    """The env kwargs a fitted policy's dataset was generated with."""
    return (d.get("dataset") or {}).get("env_kwargs")


def fit_dir(env_kwargs: Mapping[str, Any] | None = None, *, directory=None) -> Path:
    """The folder of the fit for these env arguments: ``directory`` (default :data:`FITTED_DIR`) or the first
    of its subfolders (sorted by name) whose fitted policies were fitted for ``env_kwargs``; ``directory``
    itself where none is (the lookups then find no policy for them)."""
    root = Path(FITTED_DIR if directory is None else directory)
    want = canonical_kwargs(env_kwargs)
    subs = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.name) if root.is_dir() else []
    for d in [root, *subs]:
        for n in FITTED_POLICIES:
            f = read_fitted(n, directory=d)
            if f is not None:
                if canonical_kwargs(_fitted_for(f)) == want:
                    return d
                break  # one fit per folder: its first policy names its env arguments
    return root


def fitted_policies_for(env_kwargs: Mapping[str, Any] | None = None, *, directory=None) -> tuple[str, ...]:
    """The shipped fitted baselines (:data:`FITTED_POLICIES`) fitted for these env arguments.

    A fitted policy belongs to the env arguments of the dataset it was fitted on (its JSON's
    ``dataset.env_kwargs``); for other arguments (another model, env version or reward) there is none.
    """
    want = canonical_kwargs(env_kwargs)
    directory = fit_dir(env_kwargs, directory=directory)
    out = []
    for n in FITTED_POLICIES:
        d = read_fitted(n, directory=directory)
        if d is not None and canonical_kwargs(_fitted_for(d)) == want:
            out.append(n)
    return tuple(out)


def default_policies(env_kwargs: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The built-in policies a benchmark of these env arguments runs by default: all of
    :data:`BUILTIN_POLICIES` but the fitted baselines that do not exist for them."""
    have = set(fitted_policies_for(env_kwargs))
    return tuple(n for n in BUILTIN_POLICIES if n not in FITTED_POLICIES or n in have)


def attainable_reference(env_kwargs: Mapping[str, Any] | None = None, *, directory=None) -> str | None:
    """The shipped fitted baseline that is the benchmark's attainable anchor for these env arguments.

    The fit (``python -m agents.fitted``) estimates, out of fold on its train scenarios, how well each
    observation-only policy family does and names the best (``report.json``:
    ``observation_limited_reference.best``): the best policy a learner is known to reach from the
    observation alone, and the 100 of the benchmark's second, attainable score (do-nothing 0). ``None``
    where no fitted policy exists for the env arguments.
    """
    d = fit_dir(env_kwargs, directory=directory)
    try:
        rep = json.loads((d / "report.json").read_text())
    except (OSError, ValueError):
        return None
    best = (rep.get("observation_limited_reference") or {}).get("best")
    return best if best in fitted_policies_for(env_kwargs, directory=directory) else None


def load_fitted(name: str, env_kwargs: Mapping[str, Any] | None = None, *, directory=None, env=None):
    """The shipped fitted baseline ``name`` (:data:`FITTED_POLICIES`) for these env arguments.

    Raises
    ------
    ValueError
        For an unknown name, a missing or unreadable file, a policy fitted for other env arguments, or one
        whose observation layout (bands, scales, methods) is not the env's.
    """
    from agents import baselines as B
    from agents.fitted import layout_to_json, policy_from_json

    if name not in FITTED_POLICIES:
        raise ValueError(f"unknown fitted policy {name!r}; valid: {', '.join(FITTED_POLICIES)}")
    directory = fit_dir(env_kwargs, directory=directory)
    d = read_fitted(name, directory=directory)
    if d is None:
        raise ValueError(
            f"fitted policy {name!r}: {str(_fitted_file(name, directory))!r} does not exist or is not a JSON "
            "object (fit it: python -m agents.fitted)"
        )
    fitted_for = _fitted_for(d)
    if canonical_kwargs(fitted_for) != canonical_kwargs(env_kwargs):
        raise ValueError(
            f"fitted policy {name!r} was fitted for env_kwargs {fitted_for or {}}, "
            f"not {dict(env_kwargs or {})}"
        )
    try:
        pol = policy_from_json(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"fitted policy {name!r}: {exc}") from None
    own = env is None
    env = make_eval_env(env_kwargs) if own else env
    try:
        lay = B.ObservationLayout.from_env(env)
    finally:
        if own:
            env.close()
    if layout_to_json(pol.layout) != layout_to_json(lay):
        raise ValueError(
            f"fitted policy {name!r}: its observation layout is not the env's (bands, scales or methods "
            "changed since it was fitted): refit it with python -m agents.fitted"
        )
    return pol


def build_policies(
    names: Sequence[str],
    ppo_paths: Sequence[str | os.PathLike] = (),
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    grid_scenarios: int = DEFAULT_GRID_SCENARIOS,
    cache_dir=None,
    n_workers: int = 2,
    log=print,
    scratch_dir=None,
    allow_pickle: bool = False,
    executor=None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Construct the named policies; returns ``(policies, info)`` (info: grid-search result etc.).

    Parameters
    ----------
    names : sequence of str
        Built-in policies (:data:`BUILTIN_POLICIES`).
    ppo_paths : sequence of path or policy
        Saved PPO models (``.zip``, see :class:`agents.evaluation.SB3Policy`; a model zip holds pickles
        that execute code when loaded: load only files you trust), or policy objects (anything with
        ``predict`` and a ``name``, e.g. :func:`agents.fitted.load_policy`), used as they are.
    cache_dir : path, optional
        Cache of the grid-search and oracle results; ``None``: no cache.
    scratch_dir : path, optional
        Where the oracle's result folder goes without a cache (the caller removes it); ``None``: a fresh
        temporary folder the caller must remove (``policies["oracle"].cache_dir``).
    allow_pickle : bool
        Let :class:`~agents.evaluation.SB3Policy` read a legacy ``vecnormalize.pkl`` next to a model
        (a pickle: it executes code when loaded).
    executor : tbi_env.executor.Executor, optional
        Where the grid search runs its passages (default: a local pool of ``n_workers``).
    """
    from agents import baselines as B
    from agents import grid_search as G

    env_kwargs = dict(env_kwargs or {})
    env = make_eval_env(env_kwargs)
    try:
        d = B.env_policy_defaults(env)
    finally:
        env.close()
    base_names = [n for n in names if n in B.BASELINE_NAMES]
    env = make_eval_env(env_kwargs)
    try:
        base = B.baselines_from_env(env, base_names)
    finally:
        env.close()
    policies: dict[str, Any] = {}
    info: dict[str, Any] = {
        "threshold": {"limits_mm": [float(x) for x in d["limits_mm"]], "methods": list(d["methods"])}
    }
    key = cache_key(env_kwargs)
    cache = None if cache_dir is None else Path(cache_dir)
    for n in names:
        if n in base:
            policies[n] = base[n]
        elif n == "threshold-tuned":
            gpath = None if cache is None else cache / f"grid_search_{key}_n{grid_scenarios}.json"
            if gpath is not None and gpath.is_file():
                res = G.load_result(gpath)
                log(f"grid search: cached result {gpath}")
            else:
                n_points = len(G.grid_points(G.default_grid(d["layout"].methods)))
                log(f"grid search: {n_points} threshold policies on {grid_scenarios} train scenarios ...")
                res = G.search_threshold_policy(
                    d["layout"],
                    d["limits_mm"],
                    d["methods"],
                    env_kwargs=env_kwargs,
                    scenarios=range(grid_scenarios),
                    n_workers=n_workers,
                    executor=executor,
                )
                if gpath is not None:
                    G.save_result(res, gpath)
                log(f"grid search: {res.n_evaluations} distinct passages in {res.wall_time_s:.0f} s")
            log(f"grid search: best {res.best_params} (mean train return {res.best_mean_return:.3f})")
            policies[n] = G.threshold_policy_from_params(
                d["layout"], d["limits_mm"], d["methods"], res.best_params, name="threshold-tuned"
            )
            info["grid_search"] = res.to_json() | {"table": f"{len(res.table)} rows (see grid_search json)"}
        elif n in FITTED_POLICIES:
            policies[n] = load_fitted(n, env_kwargs)
        elif n == "oracle":
            import tempfile

            from agents.oracle import OraclePolicy

            # always a result folder (a fresh temporary one without the cache), so the oracle's statistics
            # (proof, superposition error, solves) can be read back after the parallel evaluation
            if cache is not None:
                odir = cache / f"oracle_{key}"
            elif scratch_dir is not None:
                odir = Path(scratch_dir) / "oracle"
            else:
                odir = Path(tempfile.mkdtemp(prefix="tbi-oracle-"))
            policies[n] = OraclePolicy(cache_dir=odir)
        else:
            raise ValueError(
                f"unknown policy {n!r}; choose from {BUILTIN_POLICIES} (PPO models via --ppo PATH)"
            )
    for p in ppo_paths:
        # a path is a saved PPO model; a policy object (a fitted baseline of agents.fitted) is used as is
        pol = p if hasattr(p, "predict") else SB3Policy(p, allow_pickle=allow_pickle)
        name = pol.name
        i = 2
        while name in policies:
            name = f"{pol.name}#{i}"
            i += 1
        pol.name = name
        policies[name] = pol
    return policies, info
