"""The maintenance-policy benchmark: ``python -m agents.benchmark`` (also ``tbi benchmark``).

Every policy — the baselines, the grid-searched threshold policy, the oracle and any saved PPO model
given by path — is run once on each of the same fixed **test** scenarios (common random numbers, one
evaluation path, :mod:`agents.evaluation`). The benchmark prints a markdown table and writes, into
``--out``:

- ``episodes.csv`` — one row per policy and scenario (return, reward terms, cost, peaks, exceedances,
  actions), so anyone can re-aggregate;
- ``table.md`` — the table; ``summary.json`` — the same numbers plus the run's metadata (env kwargs,
  scenario set version, versions, date, machine, wall time);
- ``benchmark.png`` — per-episode returns of each policy (box and points) with the mean and its CI.

Columns: mean episode return with its 95 % percentile-bootstrap CI; interquartile mean (IQM) with its CI;
the paired mean difference to do-nothing with its bootstrap CI (scenarios resampled, both policies on the
same scenarios: the comparison common random numbers allow, far tighter than comparing the two marginal
intervals when scenarios differ much in difficulty);
the normalised score ``100 (R - R_do-nothing) / (R_oracle - R_do-nothing)`` of the mean returns, with a
paired bootstrap CI (scenarios resampled jointly for the three policies); mean maintenance cost; and the
rates (fraction of passages) of car body acceleration above the env's limit, of unloading ratio above the
env's limit, and of wheel jumps (contact lost).

Scenario splits (``tbi_env.envs.scenarios``): *train* (random resets, the grid search), *validation*
(scenarios 0–99; PPO model selection during training), *test* (0–199; this benchmark only — nothing
is trained or tuned on it).
"""

from __future__ import annotations

import argparse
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

from agents.evaluation import EpisodeRecord, SB3Policy, evaluate_policies, make_eval_env, write_csv
from agents.stats import ConfidenceInterval, iqm_ci, mean_ci, paired_difference_ci

__all__ = [
    "PolicySummary",
    "DEFAULT_POLICIES",
    "format_table",
    "main",
    "plot_returns",
    "run_benchmark",
    "summarize_records",
]

DEFAULT_POLICIES = ("do-nothing", "treat-everything", "random", "threshold", "threshold-tuned", "oracle")
DEFAULT_N_SCENARIOS = 50
DEFAULT_GRID_SCENARIOS = 16


@dataclass(frozen=True, kw_only=True)
class PolicySummary:
    """Aggregates of one policy over the benchmark scenarios."""

    policy: str
    n: int
    mean_return: ConfidenceInterval
    iqm_return: ConfidenceInterval
    score: ConfidenceInterval | None  # normalised: do-nothing 0, oracle 100
    vs_zero: ConfidenceInterval | None  # paired mean return difference to the zero anchor (do-nothing)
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
            "mean_return_minus_do_nothing_paired": ci(self.vs_zero),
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
    rp, r0, r100 = (np.asarray(a, dtype=float) for a in (rp, r0, r100))

    def score(idx):
        a, b, c = rp[idx].mean(axis=-1), r0[idx].mean(axis=-1), r100[idx].mean(axis=-1)
        den = c - b
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(den > 0, 100.0 * (a - b) / den, np.nan)

    n = rp.size
    est = float(score(np.arange(n)[None, :])[0])
    if not math.isfinite(est):
        return None
    idx = rng.integers(0, n, size=(n_resamples, n))
    boot = score(idx)
    boot = boot[np.isfinite(boot)]
    alpha = 1.0 - confidence
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return ConfidenceInterval(estimate=est, low=float(lo), high=float(hi), confidence=confidence)


def summarize_records(
    records: Sequence[EpisodeRecord],
    *,
    seed: int = 0,
    zero: str = "do-nothing",
    hundred: str = "oracle",
    n_resamples: int = 10_000,
) -> list[PolicySummary]:
    """Aggregate per-episode records into one :class:`PolicySummary` per policy (in first-seen order).

    All policies must cover the same scenarios (common random numbers). The score is computed when the
    ``zero`` and ``hundred`` anchor policies are present.
    """
    by = _by_policy(records)
    if not by:
        raise ValueError("records must not be empty")
    scen_sets = {p: sorted(d) for p, d in by.items()}
    ref = next(iter(scen_sets.values()))
    for p, s in scen_sets.items():
        if s != ref:
            raise ValueError(f"policy {p!r} was evaluated on other scenarios than the others (common random numbers)")
    rng = np.random.default_rng(seed)
    ret = {p: np.array([d[k].episode_return for k in ref]) for p, d in by.items()}
    out = []
    for p, d in by.items():
        rs = [d[k] for k in ref]
        n_pass = int(sum(r.n_passages for r in rs))
        score = vs_zero = None
        if zero in ret and hundred in ret:
            score = _score_ci(ret[p], ret[zero], ret[hundred], rng=rng, n_resamples=n_resamples)
        if zero in ret:
            vs_zero = paired_difference_ci(ret[p], ret[zero], rng=rng, n_resamples=n_resamples)
        out.append(
            PolicySummary(
                policy=p,
                n=len(rs),
                mean_return=mean_ci(ret[p], rng=rng, n_resamples=n_resamples),
                iqm_return=iqm_ci(ret[p], rng=rng, n_resamples=n_resamples),
                score=score,
                vs_zero=vs_zero,
                mean_cost_eur=float(np.mean([r.maintenance_cost_eur for r in rs])),
                carbody_rate=sum(r.carbody_exceedances for r in rs) / n_pass,
                unloading_rate=sum(r.unloading_exceedances for r in rs) / n_pass,
                wheel_jump_rate=sum(r.wheel_jumps for r in rs) / n_pass,
                n_passages=n_pass,
            )
        )
    return out


def format_table(summaries: Sequence[PolicySummary], *, limits: Mapping[str, float] | None = None) -> str:
    """Markdown table of the summaries."""
    a_lim = "" if not limits else f" > {limits['carbody_acceleration_limit']:g} m/s²"
    u_lim = "" if not limits else f" > {limits['unloading_ratio_limit']:g}"
    head = (
        "| policy | mean return [95 % CI] | IQM [95 % CI] | vs do-nothing, paired [95 % CI] "
        "| score (do-nothing 0, oracle 100) [95 % CI] "
        f"| mean cost [EUR] | car body acc.{a_lim} | unloading ratio{u_lim} | wheel jump | n |"
    )
    sep = "|" + "|".join(["---"] + ["---:"] * 9) + "|"
    rows = [head, sep]
    for s in summaries:
        score = "n/a" if s.score is None else f"{s.score.estimate:.1f} [{s.score.low:.1f}, {s.score.high:.1f}]"
        vs = "n/a" if s.vs_zero is None else f"{s.vs_zero.estimate:+.3f} [{s.vs_zero.low:+.3f}, {s.vs_zero.high:+.3f}]"
        rows.append(
            f"| {s.policy} | {s.mean_return.format('.3f')} | {s.iqm_return.format('.3f')} | {vs} | {score} "
            f"| {s.mean_cost_eur:,.0f} | {100 * s.carbody_rate:.1f} % | {100 * s.unloading_rate:.1f} % "
            f"| {100 * s.wheel_jump_rate:.1f} % | {s.n} |"
        )
    return "\n".join(rows)


def plot_returns(records: Sequence[EpisodeRecord], summaries: Sequence[PolicySummary], path) -> Path:
    """Per-episode returns per policy (box + jittered points) with the mean and its 95 % CI."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = _by_policy(records)
    names = [s.policy for s in summaries]
    fig, ax = plt.subplots(figsize=(7.5, 0.55 * len(names) + 1.6), dpi=110)
    data = [np.array([r.episode_return for r in by[n].values()]) for n in names]
    y = np.arange(len(names))[::-1]
    ax.boxplot(data, positions=y, orientation="horizontal", widths=0.5, showfliers=False,
               medianprops={"color": "0.3"}, boxprops={"color": "0.55"}, whiskerprops={"color": "0.55"},
               capprops={"color": "0.55"})
    jit = np.random.default_rng(0)
    for yi, d in zip(y, data, strict=True):
        ax.scatter(d, yi + jit.uniform(-0.18, 0.18, d.size), s=7, color="tab:blue", alpha=0.45, lw=0)
    for yi, s in zip(y, summaries, strict=True):
        m = s.mean_return
        ax.errorbar(m.estimate, yi, xerr=[[m.estimate - m.low], [m.high - m.estimate]], fmt="D", color="tab:red",
                    ms=5, capsize=3, lw=1.5, zorder=5)
    ax.set_yticks(y, names)
    ax.set_xlabel("episode return (red: mean with 95 % bootstrap CI)")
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
def _parse_scenarios(text: str) -> list[int]:
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    if not out:
        raise ValueError(f"--scenarios: no scenario in {text!r}")
    return out


def env_fingerprint() -> str:
    """Hash of the source and preset files of the solver and the env (``tbi_env/physics``, ``envs``, ``presets``).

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


def _cache_key(env_kwargs: Mapping[str, Any]) -> str:
    import hashlib

    from tbi_env.envs import scenarios as sc

    from agents.oracle import ORACLE_VERSION

    blob = json.dumps({"env_kwargs": dict(env_kwargs), "scenario_set": sc.SCENARIO_SET_VERSION,
                       "source": env_fingerprint(), "oracle": ORACLE_VERSION}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def build_policies(
    names: Sequence[str],
    ppo_paths: Sequence[str | os.PathLike] = (),
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    grid_scenarios: int = DEFAULT_GRID_SCENARIOS,
    cache_dir=None,
    n_workers: int = 2,
    log=print,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Construct the named policies; returns ``(policies, info)`` (info: grid-search result etc.)."""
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
    key = _cache_key(env_kwargs)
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
                log(f"grid search: {len(G.grid_points())} threshold policies on {grid_scenarios} train scenarios ...")
                res = G.search_threshold_policy(d["layout"], d["limits_mm"], d["methods"], env_kwargs=env_kwargs,
                                                scenarios=range(grid_scenarios), n_workers=n_workers)
                if gpath is not None:
                    G.save_result(res, gpath)
                log(f"grid search: {res.n_evaluations} distinct passages in {res.wall_time_s:.0f} s")
            log(f"grid search: best {res.best_params} (mean train return {res.best_mean_return:.3f})")
            policies[n] = G.threshold_policy_from_params(d["layout"], d["limits_mm"], d["methods"], res.best_params,
                                                         name="threshold-tuned")
            info["grid_search"] = res.to_json() | {"table": f"{len(res.table)} rows (see grid_search json)"}
        elif n == "oracle":
            import tempfile

            from agents.oracle import OraclePolicy

            # always a result folder (a fresh temporary one without the cache), so the oracle's statistics
            # (proof, superposition error, solves) can be read back after the parallel evaluation
            odir = Path(tempfile.mkdtemp(prefix="tbi-oracle-")) if cache is None else cache / f"oracle_{key}"
            policies[n] = OraclePolicy(cache_dir=odir)
        else:
            raise ValueError(f"unknown policy {n!r}; choose from {DEFAULT_POLICIES} (PPO models via --ppo PATH)")
    for p in ppo_paths:
        pol = SB3Policy(p)
        name = pol.name
        i = 2
        while name in policies:
            name = f"{pol.name}#{i}"
            i += 1
        pol.name = name
        policies[name] = pol
    return policies, info


def oracle_statistics(oracle, split: str, scenarios: Sequence[int]) -> dict[str, Any]:
    """Aggregate the oracle's per-scenario results (read from its result folder)."""
    from agents.oracle import OracleResult

    rows = []
    for k in scenarios:
        hits = sorted(Path(oracle.cache_dir).glob(f"{split}_{int(k)}_v*_p0.json"))
        if hits:
            rows.append(OracleResult.from_json(json.loads(hits[-1].read_text())))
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
        "superposition_error_max": float(max((r.superposition_error for r in rows if r.chosen_keeps_contact
                                               and math.isfinite(r.superposition_error)), default=float("nan"))),
        "n_fallback": int(sum(r.n_linear_solves == 0 for r in rows)),
        "wall_time_s_mean": float(np.mean([r.wall_time_s for r in rows])),
    }


def run_benchmark(
    *,
    policies: Sequence[str] = DEFAULT_POLICIES,
    ppo: Sequence[str] = (),
    scenarios: Sequence[int] = range(DEFAULT_N_SCENARIOS),
    split: str = "test",
    env_kwargs: Mapping[str, Any] | None = None,
    out="runs/benchmark",
    n_workers: int = 2,
    grid_scenarios: int = DEFAULT_GRID_SCENARIOS,
    cache_dir="runs/cache",
    seed: int = 0,
    plot: bool = True,
    progress: bool = True,
    log=print,
) -> dict[str, Any]:
    """Run the benchmark; write CSV, table, JSON and plot into ``out``; return the summary dict."""
    t0 = time.perf_counter()
    started = _dt.datetime.now(_dt.timezone.utc)
    env_kwargs = dict(env_kwargs or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pols, info = build_policies(policies, ppo, env_kwargs=env_kwargs, grid_scenarios=grid_scenarios,
                                cache_dir=cache_dir, n_workers=n_workers, log=log)
    env = make_eval_env(env_kwargs)
    try:
        from agents.evaluation import env_limits

        limits = env_limits(env)
    finally:
        env.close()
    log(f"evaluating {len(pols)} policies on {len(scenarios)} {split} scenarios with {n_workers} worker(s) ...")
    records = evaluate_policies(pols, list(scenarios), split=split, env_kwargs=env_kwargs, n_workers=n_workers,
                                progress=progress)
    summaries = summarize_records(records, seed=seed)
    table = format_table(summaries, limits=limits)
    if "oracle" in pols:
        info["oracle"] = oracle_statistics(pols["oracle"], split, scenarios)
        o = info["oracle"]
        log(f"oracle: proven optimal on {o['n_proven']}/{o['n']} scenarios over {o['n_candidates']} actions each; "
            f"{o['linear_solves_per_scenario']:.0f} linear + {o['full_solves_mean']:.1f} full solves per scenario "
            f"(mean); superposition error of the chosen action's reward <= {o['superposition_error_max']:.1e} "
            f"where it keeps contact ({o['n_chosen_keeps_contact']}/{o['n']} scenarios)")
    write_csv(records, out / "episodes.csv")
    (out / "table.md").write_text(table + "\n")
    if plot:
        plot_returns(records, summaries, out / "benchmark.png")
    from tbi_env.envs import scenarios as sc

    meta = {
        "env_id": "tbi_env/TrackMaintenance-v0",
        "env_kwargs": env_kwargs,
        "split": split,
        "scenarios": [int(k) for k in scenarios],
        "scenario_set_version": sc.SCENARIO_SET_VERSION,
        "env_source_fingerprint": env_fingerprint(),
        "limits": limits,
        "policies": {n: (p.describe() if hasattr(p, "describe") else {"name": n, "path": str(getattr(p, "path", ""))})
                     for n, p in pols.items()},
        "policy_info": info,
        "started_utc": started.isoformat(timespec="seconds"),
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "n_workers": n_workers,
        "bootstrap_seed": seed,
    }
    summary = {"meta": meta, "results": [s.to_json() for s in summaries], "table": table}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="python -m agents.benchmark", description=__doc__.split("\n\n")[0])
    p.add_argument("--policies", default=",".join(DEFAULT_POLICIES),
                   help=f"comma-separated policies from {','.join(DEFAULT_POLICIES)} (default: all)")
    p.add_argument("--ppo", nargs="*", default=[], metavar="MODEL.zip", help="saved PPO models to evaluate")
    p.add_argument("--scenarios", default=None, help='test scenario indices, e.g. "0-39" or "0,3,7" '
                   f"(default: 0-{DEFAULT_N_SCENARIOS - 1})")
    p.add_argument("--n-scenarios", type=int, default=None, help="use test scenarios 0 .. N-1")
    p.add_argument("--split", default="test", choices=("test", "validation"),
                   help="scenario split to evaluate on (the benchmark's is test)")
    p.add_argument("--env-kwargs", type=json.loads, default=None, help='JSON dict of env kwargs, e.g. \'{"model": "small"}\'')
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"), help="output folder")
    p.add_argument("--cache-dir", type=Path, default=Path("runs/cache"),
                   help="cache of the grid search and oracle results (keyed by env kwargs and scenario-set version)")
    p.add_argument("--no-cache", action="store_true", help="recompute the grid search and the oracle")
    p.add_argument("--n-workers", type=int, default=2, help="worker processes")
    p.add_argument("--grid-scenarios", type=int, default=DEFAULT_GRID_SCENARIOS,
                   help="train scenarios 0 .. N-1 for the threshold grid search")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    return p


def run_from_args(args) -> int:
    names = [n.strip() for n in args.policies.split(",") if n.strip()]
    if args.scenarios is not None and args.n_scenarios is not None:
        raise ValueError("give --scenarios or --n-scenarios, not both")
    if args.n_scenarios is not None:
        if args.n_scenarios < 1:
            raise ValueError(f"--n-scenarios must be >= 1, got {args.n_scenarios}")
        scen = list(range(args.n_scenarios))
    elif args.scenarios is not None:
        scen = _parse_scenarios(args.scenarios)
    else:
        scen = list(range(DEFAULT_N_SCENARIOS))
    if args.n_workers < 1:
        raise ValueError(f"--n-workers must be >= 1, got {args.n_workers}")
    if args.env_kwargs is not None and not isinstance(args.env_kwargs, dict):
        raise ValueError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    summary = run_benchmark(
        policies=names, ppo=args.ppo, scenarios=scen, split=args.split, env_kwargs=args.env_kwargs,
        out=args.out, n_workers=args.n_workers, grid_scenarios=args.grid_scenarios,
        cache_dir=None if args.no_cache else args.cache_dir, seed=args.seed, plot=not args.no_plot,
        progress=not args.no_progress, log=lambda m: print(m, file=sys.stderr),
    )
    print(summary["table"])
    print(f"\n{len(scen)} {args.split} scenarios; per-episode CSV, table, JSON and plot in {args.out} "
          f"({summary['meta']['wall_time_s']:.0f} s)")
    return 0


def main(argv=None) -> int:
    from agents.evaluation import set_single_thread

    set_single_thread()
    args = build_parser().parse_args(argv)
    try:
        return run_from_args(args)
    except (ValueError, TypeError) as exc:
        print(f"agents.benchmark: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
