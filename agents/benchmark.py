"""The maintenance-policy benchmark: ``python -m agents.benchmark`` (also ``tbi benchmark``).

Every policy — the baselines, the grid-searched threshold policy, the oracle and any saved PPO model
given by path — is run once on each of the same fixed **test** scenarios (common random numbers, one
evaluation path, :mod:`agents.evaluation`): by default the whole test split (2 000 scenarios) for every
policy but the oracle, and the first 200 of them for the oracle (~10 s of solves per scenario). The
baselines' and the oracle's episodes come from the committed reference set (:mod:`agents.reference`,
spot-checked against live runs at every use) where it covers them; everything else — the saved models
above all — is evaluated live. The benchmark prints and writes, into ``--out``:

- ``table.md`` — two markdown tables: (1) every policy but the oracle on all benchmark scenarios, (2) every
  policy *and* the oracle on the oracle's subset, with the normalised score; then, for every policy but the
  two anchors, whether its marginal 95 % CI lies entirely above those of do-nothing and treat-everything;
- ``episodes.csv`` — one row per policy and scenario (return, reward terms, cost, peaks, exceedances,
  actions), so anyone can re-aggregate; ``summary.json`` — the numbers plus the run's metadata (env kwargs,
  scenario set version, reference set and spot check, versions, date, machine, wall time);
- ``benchmark.png`` — per-episode returns of each policy (box and points) with the mean and its CI.

Fitted baselines (``--fitted POLICY.json``, :mod:`agents.fitted`) are evaluated live on every benchmark
scenario like the ``--ppo`` models (``meta["fitted"]`` names them).

Every input is checked before anything runs — above all every ``--ppo`` model (a stable-baselines3 zip
of the env's observation and action spaces, its normalisation statistics readable) — and the files are
written atomically. **A model zip holds pickles and executes code when loaded: evaluate only files you
trust.** Observation statistics are read from the ``vecnormalize.json`` ``train.py`` writes next to a
model; a legacy ``vecnormalize.pkl`` (also a pickle) only with ``--allow-pickle``.

Columns: mean episode return with its 95 % percentile-bootstrap CI; interquartile mean (IQM) with its CI;
the paired mean differences to do-nothing and to treat-everything with their bootstrap CIs (scenarios
resampled, both policies on the same scenarios: the comparison common random numbers allow, far tighter than
comparing the two marginal intervals when scenarios differ much in difficulty); the normalised score
``100 (R - R_do-nothing) / (R_oracle - R_do-nothing)`` of the mean returns, with a paired bootstrap CI
(scenarios resampled jointly for the three policies; oracle subset only); mean maintenance cost; and the
rates (fraction of passages) of car body acceleration above the env's limit, of unloading ratio above the
env's limit, and of wheel jumps. The rates judge what the env's reward judges
(``TrackMaintenanceEnv.judged_info_keys``): on v0 the raw peaks and any sample with a lost contact, on v1 the
Wb-weighted car body peak, the 20 Hz unloading ratio and a wheel lifted by height and duration.

Why 2 000 scenarios: returns range from 0 to about -30 between scenarios (a wheel jump in about half the
do-nothing passages), so the marginal 95 % CI of a mean return is about +-0.8 with 200 scenarios and +-0.25
with 2 000 — only then can two policies whose means differ by ~0.5 (a third of the oracle's gain over
do-nothing) show non-overlapping intervals.

Scenario splits (``tbi_env.envs.scenarios``): *train* (random resets, the grid search), *validation*
(scenarios 0–99; PPO model selection during training), *test* (0–1999; this benchmark only — nothing
is trained or tuned on it).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import reference as R
from agents.evaluation import EpisodeRecord, evaluate_many, make_eval_env, write_csv
from agents.registry import (
    BUILTIN_POLICIES,
    DEFAULT_GRID_SCENARIOS,
    DEFAULT_N_ORACLE,
    attainable_reference,
    build_policies,
    default_policies,
    env_fingerprint,
    json_object,
    parse_scenarios,
    ranges_text,
    scenario_set_version,
)
from agents.stats import ConfidenceInterval, iqm_ci, mean_ci, paired_bootstrap_ci, paired_difference_ci

__all__ = [
    "PolicySummary",
    "DEFAULT_POLICIES",
    "format_separation",
    "format_table",
    "main",
    "plot_returns",
    "run_benchmark",
    "separation",
    "summarize_records",
]

#: older names of what :mod:`agents.registry` now holds (kept for existing imports)
_parse_scenarios = parse_scenarios

DEFAULT_POLICIES = BUILTIN_POLICIES

JOURNAL_NAME = "episodes.journal.jsonl"
"""The journal of the completed episodes in the output folder (removed once the results are written)."""


@dataclass(frozen=True, kw_only=True)
class PolicySummary:
    """Aggregates of one policy over the benchmark scenarios."""

    policy: str
    n: int
    mean_return: ConfidenceInterval
    iqm_return: ConfidenceInterval
    score: ConfidenceInterval | None  # normalised: do-nothing 0, oracle 100
    vs_zero: ConfidenceInterval | None  # paired mean return difference to the zero anchor (do-nothing)
    vs_treat: ConfidenceInterval | None = None  # paired mean return difference to treat-everything
    score_attainable: ConfidenceInterval | None = None  # normalised: do-nothing 0, the attainable anchor 100
    mean_cost_eur: float
    carbody_rate: float  # fraction of passages with car body acceleration above the limit
    unloading_rate: float  # fraction of passages with unloading ratio above the limit
    wheel_jump_rate: float  # fraction of passages with a wheel jump
    n_passages: int

    def to_json(self) -> dict:
        def ci(c):
            return None if c is None else {"estimate": c.estimate, "low": c.low, "high": c.high}

        return {
            "policy": self.policy,
            "n_episodes": self.n,
            "n_passages": self.n_passages,
            "mean_return": ci(self.mean_return),
            "iqm_return": ci(self.iqm_return),
            "score": ci(self.score),
            "score_attainable": ci(self.score_attainable),
            "mean_return_minus_do_nothing_paired": ci(self.vs_zero),
            "mean_return_minus_treat_everything_paired": ci(self.vs_treat),
            "mean_maintenance_cost_eur": self.mean_cost_eur,
            "carbody_acceleration_exceedance_rate": self.carbody_rate,
            "unloading_ratio_exceedance_rate": self.unloading_rate,
            "wheel_jump_rate": self.wheel_jump_rate,
        }


def _by_policy(records: Sequence[EpisodeRecord]) -> dict[str, dict[int, EpisodeRecord]]:
    out: dict[str, dict[int, EpisodeRecord]] = {}
    for r in records:
        d = out.setdefault(r.policy, {})
        if r.scenario in d:
            raise ValueError(f"records: policy {r.policy!r} has scenario {r.scenario} twice")
        d[r.scenario] = r
    return out


def _score_ci(rp, r0, r100, *, rng, n_resamples=10_000, confidence=0.95) -> ConfidenceInterval | None:
    """Normalised score ``100 (mean rp - mean r0) / (mean r100 - mean r0)`` with its paired bootstrap CI
    (:func:`agents.stats.paired_bootstrap_ci`; resamples with ``mean r100 <= mean r0`` left out)."""

    def score(a, b, c, axis=-1):
        a, b, c = a.mean(axis=axis), b.mean(axis=axis), c.mean(axis=axis)
        den = c - b
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(den > 0, 100.0 * (a - b) / den, np.nan)

    return paired_bootstrap_ci((rp, r0, r100), score, rng=rng, confidence=confidence, n_resamples=n_resamples)


def summarize_records(
    records: Sequence[EpisodeRecord],
    *,
    seed: int = 0,
    zero: str = "do-nothing",
    hundred: str = "oracle",
    treat: str = "treat-everything",
    attainable: str | None = None,
    n_resamples: int = 10_000,
) -> list[PolicySummary]:
    """Aggregate per-episode records into one :class:`PolicySummary` per policy (in first-seen order).

    All policies must cover the same scenarios (common random numbers). The score is computed when the
    ``zero`` and ``hundred`` anchor policies are present; the attainable score (``zero`` 0, ``attainable``
    100: the observation-limited reference, :func:`agents.registry.attainable_reference`) when ``zero``
    and ``attainable`` are.
    """
    by = _by_policy(records)
    if not by:
        raise ValueError("records must not be empty")
    scen_sets = {p: sorted(d) for p, d in by.items()}
    ref = next(iter(scen_sets.values()))
    for p, s in scen_sets.items():
        if s != ref:
            raise ValueError(
                f"policy {p!r} was evaluated on other scenarios than the others (common random numbers)"
            )
    rng = np.random.default_rng(seed)
    ret = {p: np.array([d[k].episode_return for k in ref]) for p, d in by.items()}
    out = []
    for p, d in by.items():
        rs = [d[k] for k in ref]
        n_pass = int(sum(r.n_passages for r in rs))
        score = vs_zero = vs_treat = score_att = None
        if treat in ret:
            vs_treat = paired_difference_ci(ret[p], ret[treat], rng=rng, n_resamples=n_resamples)
        if zero in ret and hundred in ret:
            score = _score_ci(ret[p], ret[zero], ret[hundred], rng=rng, n_resamples=n_resamples)
        if zero in ret:
            vs_zero = paired_difference_ci(ret[p], ret[zero], rng=rng, n_resamples=n_resamples)
        if attainable is not None and zero in ret and attainable in ret:
            score_att = _score_ci(ret[p], ret[zero], ret[attainable], rng=rng, n_resamples=n_resamples)
        out.append(
            PolicySummary(
                policy=p,
                n=len(rs),
                mean_return=mean_ci(ret[p], rng=rng, n_resamples=n_resamples),
                iqm_return=iqm_ci(ret[p], rng=rng, n_resamples=n_resamples),
                score=score,
                vs_zero=vs_zero,
                vs_treat=vs_treat,
                score_attainable=score_att,
                mean_cost_eur=float(np.mean([r.maintenance_cost_eur for r in rs])),
                carbody_rate=sum(r.carbody_exceedances for r in rs) / n_pass,
                unloading_rate=sum(r.unloading_exceedances for r in rs) / n_pass,
                wheel_jump_rate=sum(r.wheel_jumps for r in rs) / n_pass,
                n_passages=n_pass,
            )
        )
    return out


_JUDGED_LABELS = {
    "carbody_acceleration_max": "car body acc.",
    "carbody_acceleration_weighted_max": "car body acc. (Wb)",
    "unloading_ratio_max": "unloading ratio",
    "unloading_ratio_filtered_max": "unloading ratio (20 Hz)",
    "contact_lost": "wheel jump",
    "wheel_lifted": "wheel lifted (height, duration)",
}
"""Column headers of the judged quantities (``TrackMaintenanceEnv.judged_info_keys``' values)."""


def _judged_or_raw(judged: Mapping[str, str] | None) -> tuple[str, str, str]:
    from tbi_env.envs.reward import RewardFn

    j = {**RewardFn.judged_info_keys, **dict(judged or {})}
    return j["carbody_acceleration"], j["unloading_ratio"], j["wheel_lift"]


def format_table(
    summaries: Sequence[PolicySummary],
    *,
    limits: Mapping[str, float] | None = None,
    score: bool = True,
    attainable: str | None = None,
    judged: Mapping[str, str] | None = None,
) -> str:
    """Markdown table of the summaries (``score=False`` drops the normalised-score column; ``attainable``,
    the name of the attainable anchor, adds the attainable-score column where the summaries have it;
    ``judged``, the env's ``judged_info_keys``, names the judged quantities in the rate columns' headers)."""
    a_lim = "" if not limits else f" > {limits['carbody_acceleration_limit']:g} m/s²"
    u_lim = "" if not limits else f" > {limits['unloading_ratio_limit']:g}"
    a_name, u_name, j_name = (_JUDGED_LABELS.get(k, k) for k in _judged_or_raw(judged))

    def paired(c):
        return "n/a" if c is None else f"{c.estimate:+.3f} [{c.low:+.3f}, {c.high:+.3f}]"

    cols = [
        "policy",
        "mean return [95 % CI]",
        "IQM [95 % CI]",
        "vs do-nothing, paired [95 % CI]",
        "vs treat-everything, paired [95 % CI]",
    ]
    if score:
        cols.append("score (do-nothing 0, oracle 100) [95 % CI]")
    att = attainable is not None and any(s.score_attainable is not None for s in summaries)
    if att:
        cols.append(f"score (do-nothing 0, {attainable} 100) [95 % CI]")
    cols += ["mean cost [EUR]", f"{a_name}{a_lim}", f"{u_name}{u_lim}", j_name, "n"]
    rows = ["| " + " | ".join(cols) + " |", "|" + "|".join(["---"] + ["---:"] * (len(cols) - 1)) + "|"]
    for s in summaries:
        cells = [
            s.policy,
            s.mean_return.format(".3f"),
            s.iqm_return.format(".3f"),
            paired(s.vs_zero),
            paired(s.vs_treat),
        ]
        if score:
            cells.append(
                "n/a"
                if s.score is None
                else f"{s.score.estimate:.1f} [{s.score.low:.1f}, {s.score.high:.1f}]"
            )
        if att:
            c = s.score_attainable
            cells.append("n/a" if c is None else f"{c.estimate:.1f} [{c.low:.1f}, {c.high:.1f}]")
        cells += [
            f"{s.mean_cost_eur:,.0f}",
            f"{100 * s.carbody_rate:.1f} %",
            f"{100 * s.unloading_rate:.1f} %",
            f"{100 * s.wheel_jump_rate:.1f} %",
            f"{s.n}",
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def separation(
    summaries: Sequence[PolicySummary],
    against: Sequence[str] = ("do-nothing", "treat-everything"),
    policies: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Whether each policy's marginal 95 % CI of the mean return lies entirely above that of each of
    ``against`` (the strict criterion: no overlap, ignoring the pairing of scenarios).

    Returns one dict per (policy, reference): ``gap`` is the policy's lower CI bound minus the reference's
    upper bound (> 0: ``separated``); ``verdict`` is ``"above"``, ``"below"`` (entirely below) or
    ``"overlapping"``; ``distance`` is the signed distance between the two intervals (``gap`` when above, the
    policy's upper bound minus the reference's lower bound when below, 0 when they overlap).
    """
    by = {s.policy: s for s in summaries}
    names = [s.policy for s in summaries if s.policy not in against] if policies is None else list(policies)
    out = []
    for p in names:
        for a in against:
            if p in by and a in by:
                gap = by[p].mean_return.low - by[a].mean_return.high
                below = by[p].mean_return.high < by[a].mean_return.low
                verdict = "above" if gap > 0 else ("below" if below else "overlapping")
                distance = {
                    "above": gap,
                    "below": by[p].mean_return.high - by[a].mean_return.low,
                    "overlapping": 0.0,
                }[verdict]
                out.append(
                    {
                        "policy": p,
                        "against": a,
                        "gap": float(gap),
                        "distance": float(distance),
                        "separated": bool(gap > 0),
                        "verdict": verdict,
                        "policy_ci": [by[p].mean_return.low, by[p].mean_return.high],
                        "against_ci": [by[a].mean_return.low, by[a].mean_return.high],
                    }
                )
    return out


def format_separation(rows: Sequence[Mapping[str, Any]]) -> str:
    """One line per (policy, reference) of :func:`separation`: the verdict, both intervals and how far apart
    they are (``gap`` above or below; for overlapping intervals how far the policy's lower bound is below the
    reference's upper bound)."""
    lines = []
    for r in rows:
        text = {"above": "entirely above", "below": "entirely below", "overlapping": "overlapping"}[
            r["verdict"]
        ]
        if r["verdict"] == "overlapping":
            how = f"short of separating by {-r['gap']:.3f}"
        else:
            how = f"gap {r['distance']:+.3f}"
        lines.append(
            f"- {r['policy']} vs {r['against']}: marginal 95 % CI {text} "
            f"([{r['policy_ci'][0]:.3f}, {r['policy_ci'][1]:.3f}] vs "
            f"[{r['against_ci'][0]:.3f}, {r['against_ci'][1]:.3f}]; {how})"
        )
    return "\n".join(lines)


def plot_returns(records: Sequence[EpisodeRecord], summaries: Sequence[PolicySummary], path) -> Path:
    """Per-episode returns per policy (box + jittered points) with the mean and its 95 % CI."""
    from tbi_env._optional import require

    matplotlib = require("matplotlib", extra="plot", feature="the benchmark's returns plot")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = _by_policy(records)
    names = [s.policy for s in summaries]
    fig, ax = plt.subplots(figsize=(7.5, 0.55 * len(names) + 1.6), dpi=110)
    data = [np.array([r.episode_return for r in by[n].values()]) for n in names]
    y = np.arange(len(names))[::-1]
    ax.boxplot(
        data,
        positions=y,
        orientation="horizontal",
        widths=0.5,
        showfliers=False,
        medianprops={"color": "0.3"},
        boxprops={"color": "0.55"},
        whiskerprops={"color": "0.55"},
        capprops={"color": "0.55"},
    )
    jit = np.random.default_rng(0)
    for yi, d in zip(y, data, strict=True):
        ax.scatter(d, yi + jit.uniform(-0.18, 0.18, d.size), s=7, color="tab:blue", alpha=0.45, lw=0)
    for yi, s in zip(y, summaries, strict=True):
        m = s.mean_return
        ax.errorbar(
            m.estimate,
            yi,
            xerr=[[m.estimate - m.low], [m.high - m.estimate]],
            fmt="D",
            color="tab:red",
            ms=5,
            capsize=3,
            lw=1.5,
            zorder=5,
        )
    ax.set_yticks(y, names)
    lo = min(float(np.min(d)) for d in data)
    if lo < -50.0:  # a few extreme scenarios would squeeze the bulk and the CIs into a corner
        ax.set_xscale("symlog", linthresh=2.0, linscale=1.5)
        ax.set_xlim(right=max(0.0, max(float(np.max(d)) for d in data)) + 0.3)
    ax.set_xlabel(
        "episode return (red: mean with 95 % bootstrap CI)" + (", symlog axis" if lo < -50.0 else "")
    )
    ax.set_title("tbi_env/TrackMaintenance-v0 — test scenarios", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------------
def oracle_statistics(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate the oracle's per-scenario search results (``OracleResult.to_json()`` dicts)."""
    from agents.oracle import OracleResult

    rows = [OracleResult.from_json(r) for r in results]
    if not rows:
        return {"n": 0}
    return {
        "n": len(rows),
        "n_proven": int(sum(r.proven for r in rows)),
        "n_candidates": int(rows[0].n_candidates),
        "linear_solves_per_scenario": float(np.mean([r.n_linear_solves for r in rows])),
        "full_solves_mean": float(np.mean([r.n_full_solves for r in rows])),
        "full_solves_max": int(max(r.n_full_solves for r in rows)),
        "scenarios_with_contact_losing_candidates": int(sum(r.n_contact_lost > 0 for r in rows)),
        "n_chosen_keeps_contact": int(sum(r.chosen_keeps_contact for r in rows)),
        "superposition_error_max": float(
            max(
                (
                    r.superposition_error
                    for r in rows
                    if r.chosen_keeps_contact and math.isfinite(r.superposition_error)
                ),
                default=float("nan"),
            )
        ),
        "n_fallback": int(sum(r.n_linear_solves == 0 for r in rows)),
        "wall_time_s_mean": float(np.mean([r.wall_time_s for r in rows])),
    }


def _use_reference(names, want, *, env_kwargs, split, grid_scenarios, reference_dir, log):
    """Stored records of the reference set for the policies it validly covers; updates ``want`` in place."""
    info: dict[str, Any] = {"used_for": {}}
    ref = R.load_reference(env_kwargs, split, reference_dir)
    if ref is None:
        info["status"] = "no reference set for these env kwargs and split"
        return {}, info, None
    info["path"] = str(ref.path)
    info["generated"] = ref.meta.get("generated", {})
    defs = R.policy_definitions(env_kwargs, grid_scenarios=grid_scenarios)
    usable = []
    for p in names:
        if p not in ref.records:
            continue
        if ref.meta.get("policies", {}).get(p) != defs.get(p):
            log(f"reference: the definition of {p!r} differs from the stored one; evaluating it live")
            continue
        usable.append(p)
    if not usable:
        info["status"] = "no usable policy"
        return {}, info, ref
    t0 = time.perf_counter()
    among = sorted({k for p in usable for k in want[p]})
    live = R.live_policies(ref, env_kwargs)
    sub = R.ReferenceSet(records={p: ref.records[p] for p in usable}, meta=ref.meta, path=ref.path)
    problems = R.spot_check(sub, live, among=among, env_kwargs=env_kwargs, n_workers=1)
    n_checked = sum(len(R.spot_check_scenarios(sub, p, among=among)) for p in usable)
    info["spot_check"] = {
        "episodes": n_checked,
        "problems": problems,
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }
    if problems:
        for msg in problems[:5]:
            log(f"reference: spot check FAILED: {msg}")
        log("reference: the stored results do not reproduce with this code; evaluating every policy live")
        info["status"] = "spot check failed"
        return {}, info, ref
    log(
        f"reference: {ref.path.name} (assembled {info['generated'].get('utc', '?')}); spot check of "
        f"{n_checked} stored episodes reproduced to rtol {R.RTOL:g}"
    )
    stored: dict[str, list[EpisodeRecord]] = {}
    for p in usable:
        have, missing = ref.split_records(p, want[p])
        stored[p] = have
        want[p] = missing
        info["used_for"][p] = len(have)
    info["status"] = "used"
    return stored, info, ref


def run_benchmark(
    *,
    policies: Sequence[str] | None = None,
    ppo: Sequence[str] = (),
    fitted: Sequence[str] = (),
    scenarios: Sequence[int] | None = None,
    oracle_scenarios: Sequence[int] | None = None,
    split: str = "test",
    env_kwargs: Mapping[str, Any] | None = None,
    out="runs/benchmark",
    n_workers: int = 2,
    grid_scenarios: int = DEFAULT_GRID_SCENARIOS,
    cache_dir="runs/cache",
    reference: bool = True,
    reference_dir=None,
    seed: int = 0,
    plot: bool = True,
    progress: bool = True,
    log=print,
    allow_pickle: bool = False,
    ray_address: str | None = None,
    executor=None,
) -> dict[str, Any]:
    """Run the benchmark; write CSV, table, JSON and plot into ``out``; return the summary dict.

    Every input is checked before anything is evaluated or written — the scenarios, the policies, the env
    arguments, the folders and every ``ppo`` model (a zip of the env's spaces, its normalisation
    statistics readable) — and the results are written atomically (a temporary file in ``out``, then
    ``os.replace``); the oracle's scratch folder (without a cache) is removed at the end.

    Every episode is journalled in ``out`` as it completes (``episodes.journal.jsonl``, removed once the
    results are written): a run interrupted as a whole and started again with the same arguments
    evaluates only the episodes that had not finished.

    Parameters
    ----------
    ppo : sequence of path
        Saved PPO models (``.zip``). **A model zip holds pickles and executes code when loaded: evaluate
        only files you trust.** Their statistics are read from the JSON saved next to them
        (``vecnormalize.json``); a legacy ``vecnormalize.pkl`` only with ``allow_pickle``.
    fitted : sequence of path
        Fitted baselines (JSON of :func:`agents.fitted.save_policy`), evaluated live on ``scenarios`` like
        the ``ppo`` models.
    scenarios : sequence of int, optional
        Scenarios of ``split`` for every policy but the oracle (default: the whole split, 2 000 for test).
    oracle_scenarios : sequence of int, optional
        Scenarios for the oracle, a subset of ``scenarios`` (default: those below ``DEFAULT_N_ORACLE`` = 200;
        ~10 s of solves per scenario). The normalised score is computed on this subset.
    reference : bool
        Take the baselines' and the oracle's episodes from the committed reference set
        (:mod:`agents.reference`) where it covers them and its spot check passes; evaluate the rest live.
    allow_pickle : bool
        Read a legacy ``vecnormalize.pkl`` next to a ``ppo`` model that has no ``vecnormalize.json``
        (a pickle: it executes code when loaded).
    ray_address : str, optional
        Run the episodes and the grid search on Ray (:func:`tbi_env.executor.make_executor`: ``"local"``
        for a local cluster of ``n_workers`` CPUs, ``"auto"``, ``"host:port"``); default the local process
        pool of ``n_workers``. The records are identical either way.
    executor : tbi_env.executor.Executor, optional
        An executor to use instead (left open).
    """
    import tempfile

    from agents.evaluation import SB3Policy, env_limits, judged_keys
    from tbi_env.envs import scenarios as sc
    from tbi_env.executor import check_ray_argument

    t0 = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC)
    # ---- every check first: nothing is evaluated or written before all inputs are known to be good
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise TypeError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    env_kwargs = dict(env_kwargs or {})
    n_split = sc.n_scenarios(split)
    scenarios = list(range(n_split)) if scenarios is None else [int(k) for k in scenarios]
    if not scenarios:
        raise ValueError("scenarios must not be empty")
    if len(set(scenarios)) != len(scenarios):
        raise ValueError("scenarios: an index appears twice")
    for k in scenarios:
        sc.check_scenario(split, k)
    if oracle_scenarios is None:
        oracle_scenarios = [k for k in scenarios if k < DEFAULT_N_ORACLE]
    else:
        oracle_scenarios = [int(k) for k in oracle_scenarios]
        extra = sorted(set(oracle_scenarios) - set(scenarios))
        if extra:
            raise ValueError(f"oracle_scenarios must be a subset of scenarios; {extra[:5]} are not")
    names = list(default_policies(env_kwargs) if policies is None else policies)
    for n in names:
        if n not in DEFAULT_POLICIES:
            raise ValueError(
                f"unknown policy {n!r}; choose from {DEFAULT_POLICIES} (PPO models via --ppo PATH)"
            )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"policies: {twice} given twice")
    if not names and not ppo and not fitted:
        raise ValueError("no policy to evaluate: give --policies and/or --ppo MODEL.zip")
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or not 1 <= n_workers <= 256:
        raise ValueError(f"n_workers must be an integer in 1..256, got {n_workers!r}")
    if ray_address is not None and executor is not None:
        raise ValueError("give ray_address or executor, not both")
    check_ray_argument("ray_address", ray_address)
    n_train = sc.n_scenarios("train")
    if "threshold-tuned" in names and (
        isinstance(grid_scenarios, bool)
        or not isinstance(grid_scenarios, int)
        or not 1 <= grid_scenarios <= n_train
    ):
        raise ValueError(f"grid_scenarios must be an integer in 1..{n_train}, got {grid_scenarios!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed (of the bootstrap) must be an integer >= 0, got {seed!r}")
    if reference and reference_dir is not None and not Path(reference_dir).is_dir():
        raise ValueError(f"reference_dir: {str(reference_dir)!r} is not a folder")
    if cache_dir is not None and Path(cache_dir).exists() and not Path(cache_dir).is_dir():
        raise ValueError(f"cache_dir: {str(cache_dir)!r} exists and is not a folder")
    out = Path(out)
    _check_out_folder(out, "out")
    try:
        env = make_eval_env(env_kwargs)
    except (ValueError, TypeError, KeyError, OSError) as exc:  # any refusal of the env's arguments
        kind = TypeError if isinstance(exc, TypeError) else ValueError
        raise kind(f"env_kwargs {env_kwargs}: {exc}") from None
    try:
        limits = env_limits(env)
        judged = judged_keys(env)
        obs_shape = tuple(env.observation_space.shape)
        nvec = [int(x) for x in env.action_space.nvec]
    finally:
        env.close()
    ppo_pols = []
    for path in ppo:  # every model checked (zip, statistics, spaces) before anything is evaluated
        try:
            pol = SB3Policy(path, allow_pickle=allow_pickle)
        except ValueError as exc:
            raise ValueError(f"--ppo {str(path)!r}: {exc}") from None
        shape, mvec = pol.info.get("obs_shape"), pol.info.get("nvec")
        if shape is not None and tuple(shape) != obs_shape:
            raise ValueError(
                f"--ppo {str(path)!r}: the model's observations have shape {tuple(shape)}, the env's "
                f"{obs_shape} (trained with other env_kwargs?)"
            )
        if mvec is not None and mvec != nvec:
            raise ValueError(
                f"--ppo {str(path)!r}: the model's actions are MultiDiscrete({mvec}), the env's "
                f"MultiDiscrete({nvec}) (trained with other env_kwargs?)"
            )
        ppo_pols.append(pol)
    fitted_pols = []
    for path in fitted:  # every fitted policy read and checked against the env's spaces first
        from agents.fitted import load_policy

        try:
            pol = load_policy(path)
        except ValueError as exc:
            raise ValueError(f"--fitted {str(path)!r}: {exc}") from None
        lay = pol.layout
        if (lay.n_obs,) != obs_shape or [lay.n_choices] * lay.n_bands != nvec:
            raise ValueError(
                f"--fitted {str(path)!r}: the policy's observations ({lay.n_obs},) and actions "
                f"MultiDiscrete({[lay.n_choices] * lay.n_bands}) are not the env's {obs_shape} and "
                f"MultiDiscrete({nvec}) (fitted with other env_kwargs?)"
            )
        fitted_pols.append(pol)
    if "oracle" in names and not oracle_scenarios:
        log("oracle: no oracle scenario among the benchmark scenarios; the oracle is left out")
        names.remove("oracle")
    from tbi_env.executor import make_executor

    own = executor is None
    ex = make_executor(ray_address, n_workers) if own else executor
    with (
        ex if own else contextlib.nullcontext(),
        tempfile.TemporaryDirectory(prefix="tbi-benchmark-") as scratch,
    ):
        return _evaluate_and_write(
            names=names,
            ppo_pols=ppo_pols + fitted_pols,
            n_fitted=len(fitted_pols),
            scenarios=scenarios,
            oracle_scenarios=oracle_scenarios,
            split=split,
            env_kwargs=env_kwargs,
            out=out,
            n_workers=n_workers,
            grid_scenarios=grid_scenarios,
            cache_dir=cache_dir,
            reference=reference,
            reference_dir=reference_dir,
            seed=seed,
            plot=plot,
            progress=progress,
            log=log,
            limits=limits,
            judged=judged,
            scratch_dir=Path(scratch),
            t0=t0,
            started=started,
            executor=ex,
        )


def _check_out_folder(out: Path, name: str) -> None:
    """``out`` is a folder, or can be created in a folder this process may write."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{name}: {str(out)!r} exists and is not a folder")
    anc = out
    while not anc.exists() and anc.parent != anc:
        anc = anc.parent
    if not anc.is_dir():
        raise ValueError(f"{name}: {str(anc)!r} is a file, so {str(out)!r} cannot be created")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{name}: no permission to write in {str(anc)!r}")


def _evaluate_and_write(
    *,
    names,
    ppo_pols,
    scenarios,
    oracle_scenarios,
    n_fitted=0,
    split,
    env_kwargs,
    out: Path,
    n_workers,
    grid_scenarios,
    cache_dir,
    reference,
    reference_dir,
    seed,
    plot,
    progress,
    log,
    limits,
    judged=None,
    scratch_dir: Path,
    t0: float,
    started,
    executor,
) -> dict[str, Any]:
    """The benchmark once its inputs are checked (:func:`run_benchmark`): evaluate, aggregate, write."""
    from agents.model_files import atomic_path, atomic_write_text

    want = {p: list(oracle_scenarios if p == "oracle" else scenarios) for p in names}
    stored: dict[str, list[EpisodeRecord]] = {}
    ref_info: dict[str, Any] = {"status": "not requested"}
    ref = None
    if reference:
        stored, ref_info, ref = _use_reference(
            names,
            want,
            env_kwargs=env_kwargs,
            split=split,
            grid_scenarios=grid_scenarios,
            reference_dir=reference_dir,
            log=log,
        )
    live_names = [p for p in names if want[p]]
    pols, info = build_policies(
        live_names,
        ppo_pols,
        env_kwargs=env_kwargs,
        grid_scenarios=grid_scenarios,
        cache_dir=cache_dir,
        n_workers=n_workers,
        log=log,
        scratch_dir=scratch_dir,
        executor=executor,
    )
    if "threshold-tuned" in ref_info.get("used_for", {}):  # filled only when the set is used
        info.setdefault("grid_search", ref.meta.get("grid_search"))
    ppo_names = [n for n in pols if n not in live_names]  # the PPO models and the --fitted policies
    fitted_names = ppo_names[len(ppo_names) - n_fitted :] if n_fitted else []
    # one job of independent tasks for every live policy (each on its scenarios), journalled in `out`
    jobs = {p: (pols[p], want[p]) for p in live_names}
    jobs.update({n: (pols[n], list(scenarios)) for n in ppo_names})
    ex_info = executor.describe()
    where = f"{ex_info['n_workers']} {ex_info['kind']} worker(s)"
    for p, (_, ks) in jobs.items():
        log(f"evaluating {p} on {len(ks)} {split} scenarios with {where} ...")
    journal = out / JOURNAL_NAME
    live_records: dict[str, list[EpisodeRecord]] = {}
    if jobs:
        out.mkdir(parents=True, exist_ok=True)
        live_records = evaluate_many(
            jobs, split=split, env_kwargs=env_kwargs, progress=progress, executor=executor, journal=journal
        )
    records: list[EpisodeRecord] = []
    for p in names + ppo_names:
        records.extend(sorted(stored.get(p, []) + live_records.get(p, []), key=lambda r: r.scenario))
    main_recs = [r for r in records if r.policy != "oracle"]
    oset = set(oracle_scenarios)
    sub_recs = [r for r in records if r.scenario in oset] if "oracle" in names else []
    att = attainable_reference(env_kwargs)
    att = att if att in names else None
    summaries = summarize_records(main_recs, seed=seed, attainable=att) if main_recs else []
    sub_summaries = summarize_records(sub_recs, seed=seed, attainable=att) if sub_recs else []
    sep = separation(
        summaries,
        policies=[s.policy for s in summaries if s.policy not in ("do-nothing", "treat-everything")],
    )
    parts = []
    if summaries:
        parts.append(
            f"All {len(scenarios)} {split} scenarios:\n\n"
            + format_table(summaries, limits=limits, score=False, attainable=att, judged=judged)
        )
    if sub_summaries:
        parts.append(
            f"Oracle subset ({ranges_text(oracle_scenarios)}, {len(oracle_scenarios)} scenarios; "
            "every policy on the same scenarios):\n\n"
            + format_table(sub_summaries, limits=limits, attainable=att, judged=judged)
        )
    if sep:
        parts.append("Marginal 95 % CIs of the mean return (all scenarios):\n\n" + format_separation(sep))
    table = "\n\n".join(parts)
    if "oracle" in names:
        ores = {} if ref is None else {int(k): v for k, v in (ref.meta.get("oracle_results") or {}).items()}
        if "oracle" in pols:
            ores.update(pols["oracle"].cached_results(pols["oracle"].cache_dir, split, want["oracle"]))
        info["oracle"] = o = oracle_statistics([ores[k] for k in oracle_scenarios if k in ores])
        if o["n"]:
            log(
                f"oracle: proven optimal on {o['n_proven']}/{o['n']} scenarios over {o['n_candidates']} "
                f"actions each; {o['linear_solves_per_scenario']:.0f} linear + "
                f"{o['full_solves_mean']:.1f} full solves per scenario (mean); superposition error of the "
                f"chosen action's reward <= {o['superposition_error_max']:.1e} where it keeps contact "
                f"({o['n_chosen_keeps_contact']}/{o['n']})"
            )
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "episodes.csv") as tmp:
        write_csv(records, tmp)
    atomic_write_text(out / "table.md", table + "\n")
    if plot and summaries:
        with atomic_path(out / "benchmark.png") as tmp:
            plot_returns(main_recs, summaries, tmp)

    def describe(n, p):
        if hasattr(p, "describe"):
            return p.describe()
        return {"name": n, "path": str(getattr(p, "path", ""))}

    pol_meta = {n: describe(n, p) for n, p in pols.items()}
    if ref is not None:
        for p in ref_info.get("used_for", {}):
            pol_meta.setdefault(p, ref.meta.get("policies", {}).get(p, {"name": p}))
    meta = {
        "env_id": "tbi_env/TrackMaintenance-v0",
        "env_kwargs": env_kwargs,
        "split": split,
        "scenarios": ranges_text(scenarios),
        "oracle_scenarios": ranges_text(oracle_scenarios) if "oracle" in names else None,
        "scenario_set_version": scenario_set_version(env_kwargs),
        "env_source_fingerprint": env_fingerprint(),
        "limits": limits,
        "judged_info_keys": dict(judged or {}),
        "policies": pol_meta,
        "policy_info": info,
        "fitted": fitted_names,
        "attainable_anchor": att,
        "reference": ref_info,
        "started_utc": started.isoformat(timespec="seconds"),
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "n_workers": n_workers,
        "executor": ex_info,
        "bootstrap_seed": seed,
    }
    summary = {
        "meta": meta,
        "results": [s.to_json() for s in summaries],
        "results_oracle_subset": [s.to_json() for s in sub_summaries],
        "separation": sep,
        "table": table,
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=str))
    journal.unlink(missing_ok=True)  # the results are written: nothing left to resume
    return summary


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    from tbi_env.executor import add_ray_argument

    p = parser or argparse.ArgumentParser(
        prog="python -m agents.benchmark",
        description=__doc__.split("\n\n")[0],
        epilog="Model zips (--ppo) and .pkl files (--allow-pickle) hold pickles and execute code when "
        "loaded: load only files you trust.",
    )
    p.add_argument(
        "--policies",
        default=None,
        help=f"comma-separated policies from {','.join(DEFAULT_POLICIES)} (default: all that exist for the "
        "env arguments: the fitted baselines only for those they were fitted for)",
    )
    p.add_argument(
        "--ppo",
        nargs="*",
        default=[],
        metavar="MODEL.zip",
        help="saved PPO models to evaluate (all checked before anything runs; a model zip holds pickles "
        "and executes code when loaded: only files you trust)",
    )
    p.add_argument(
        "--fitted",
        nargs="*",
        default=[],
        metavar="POLICY.json",
        help="fitted baselines (JSON of python -m agents.fitted), evaluated like the --ppo models",
    )
    p.add_argument(
        "--allow-pickle",
        action="store_true",
        help="read a legacy vecnormalize.pkl next to a --ppo model without vecnormalize.json (a pickle: "
        "executes code when loaded)",
    )
    p.add_argument(
        "--scenarios",
        default=None,
        help='scenario indices, e.g. "0-39" or "0,3,7" (default: the whole split: test 0-1999)',
    )
    p.add_argument(
        "--oracle-scenarios",
        default=None,
        help=f"scenarios for the oracle, a subset of --scenarios (default: those below {DEFAULT_N_ORACLE}); "
        "the normalised score is computed on them",
    )
    p.add_argument("--n-scenarios", type=int, default=None, help="use test scenarios 0 .. N-1")
    p.add_argument(
        "--split",
        default="test",
        choices=("test", "validation"),
        help="scenario split to evaluate on (the benchmark's is test)",
    )
    p.add_argument(
        "--env-kwargs",
        type=json_object,
        default=None,
        help='JSON dict of env kwargs, e.g. \'{"model": "small"}\'',
    )
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"), help="output folder")
    p.add_argument(
        "--cache-dir",
        type=Path,
        default=Path("runs/cache"),
        help="cache of the grid search and oracle results (keyed by env kwargs and scenario-set version)",
    )
    p.add_argument("--no-cache", action="store_true", help="recompute the grid search and the oracle")
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="evaluate the baselines and the oracle live instead of using the committed reference set "
        "(agents/results, see agents.reference)",
    )
    p.add_argument(
        "--reference-dir", type=Path, default=None, help="folder of reference sets (default agents/results)"
    )
    p.add_argument("--n-workers", type=int, default=2, help="worker processes")
    add_ray_argument(p)
    p.add_argument(
        "--grid-scenarios",
        type=int,
        default=DEFAULT_GRID_SCENARIOS,
        help="train scenarios 0 .. N-1 for the threshold grid search",
    )
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--protocol",
        action="store_true",
        help="also write protocol.md / protocol.json (agents.protocol): CVaR10 and exceedance magnitudes, "
        "every policy paired against the best baseline with the probability of improvement, and the --ppo "
        "models as the training seeds of one method (per-seed rows, mean and CI over seeds)",
    )
    return p


def run_from_args(args) -> int:
    """Run the benchmark from parsed arguments (:func:`build_parser`); print the table; return 0."""
    from tbi_env.envs import scenarios as sc
    from tbi_env.executor import check_ray_argument

    check_ray_argument("--ray", getattr(args, "ray", None))
    if args.policies is None:
        names = list(default_policies(args.env_kwargs))
    else:
        names = [n.strip() for n in args.policies.split(",") if n.strip()]
        if not names and args.policies.strip():
            raise ValueError(f"--policies: no policy in {args.policies!r}")
    n_split = sc.n_scenarios(args.split)
    if args.scenarios is not None and args.n_scenarios is not None:
        raise ValueError("give --scenarios or --n-scenarios, not both")
    if args.n_scenarios is not None:
        if not 1 <= args.n_scenarios <= n_split:
            raise ValueError(
                f"--n-scenarios must be in 1..{n_split} (the size of the {args.split} split), "
                f"got {args.n_scenarios}"
            )
        scen = list(range(args.n_scenarios))
    elif args.scenarios is not None:
        scen = parse_scenarios(args.scenarios, name="--scenarios", n_max=n_split)
    else:
        scen = None
    oscen = (
        None
        if args.oracle_scenarios is None
        else parse_scenarios(args.oracle_scenarios, name="--oracle-scenarios", n_max=n_split)
    )
    if not 1 <= args.n_workers <= 256:
        raise ValueError(f"--n-workers must be in 1..256, got {args.n_workers}")
    n_train = sc.n_scenarios("train")
    if not 1 <= args.grid_scenarios <= n_train:
        raise ValueError(f"--grid-scenarios must be in 1..{n_train}, got {args.grid_scenarios}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.env_kwargs is not None and not isinstance(args.env_kwargs, dict):
        raise ValueError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    if args.reference_dir is not None and not args.reference_dir.is_dir():
        raise ValueError(f"--reference-dir: {str(args.reference_dir)!r} is not a folder")
    if args.reference_dir is not None and args.no_reference:
        raise ValueError("--reference-dir names the reference sets to use; --no-reference uses none")
    summary = run_benchmark(
        policies=names,
        ppo=args.ppo,
        fitted=args.fitted,
        scenarios=scen,
        oracle_scenarios=oscen,
        split=args.split,
        env_kwargs=args.env_kwargs,
        reference=not args.no_reference,
        reference_dir=args.reference_dir,
        allow_pickle=args.allow_pickle,
        out=args.out,
        n_workers=args.n_workers,
        grid_scenarios=args.grid_scenarios,
        cache_dir=None if args.no_cache else args.cache_dir,
        seed=args.seed,
        plot=not args.no_plot,
        progress=not args.no_progress,
        log=lambda m: print(m, file=sys.stderr),
        ray_address=args.ray,
    )
    print(summary["table"])
    if getattr(args, "protocol", False):
        from agents.evaluation import read_csv
        from agents.seed_study import study_report

        fitted_names = list(summary["meta"].get("fitted") or [])
        ppo_names = [
            r["policy"]
            for r in summary["results"]
            if r["policy"] not in DEFAULT_POLICIES and r["policy"] not in fitted_names
        ]
        report = study_report(
            read_csv(args.out / "episodes.csv"),
            limits=summary["meta"]["limits"],
            groups={"ppo": ppo_names} if ppo_names else {},
            baselines=[n for n in names if n != "oracle"] + fitted_names,
            out=args.out,
            seed=args.seed,
            plot=False,
        )
        print("\n" + report["table"])
    print(
        f"\n{summary['meta']['scenarios']} of {args.split}; per-episode CSV, table, JSON and plot in "
        f"{args.out} ({summary['meta']['wall_time_s']:.0f} s)"
    )
    return 0


def main(argv=None) -> int:
    from agents.evaluation import set_single_thread

    set_single_thread()
    args = build_parser().parse_args(argv)
    try:
        return run_from_args(args)
    except (ValueError, TypeError, OSError) as exc:
        print(f"agents.benchmark: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
