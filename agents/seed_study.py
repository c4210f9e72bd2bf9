"""The seed study in one command: ``python -m agents.seed_study``.

Trains PPO with ``K`` training seeds at one sample budget (``agents.train.main`` with ``--seed s --out
<out>/<s> --total-steps N``; a seed whose folder already holds a finished run of that seed is not trained
again, so an interrupted study continues), benchmarks the ``K`` final models beside the baselines on the
same test scenarios (:func:`agents.benchmark.run_benchmark`, into ``<out>/benchmark``), and writes into
``<out>`` (:mod:`agents.protocol`):

- ``protocol.md`` / ``protocol.json`` — per-seed rows and the across-seed mean with its 95 % bootstrap CI
  over seeds (mean return, IQM, CVaR10; the normalised score on the oracle subset); the tails (CVaR10 with
  its CI over scenarios, exceedance rates and mean excess over the env's limits where exceeded); every
  policy paired against the best baseline (mean difference with a paired bootstrap CI, probability of
  improvement as ``rliable`` defines it, win and loss rates);
- ``curves_steps.csv``, ``curves_wall.csv``, ``curves.json`` and ``curves.png`` — learning curves (validation
  return, or the score with ``--curve-anchors R0,R100``: the mean validation returns of do-nothing and the
  oracle on the training run's evaluation scenarios) against environment steps (passages) and wall time,
  median and interquartile band across seeds.

The issue's protocol asks for at least five seeds per learned method at a stated budget; the defaults are
seeds 0–4 and the budget of the hyperparameter file.

Example::

    python -m agents.seed_study --seeds 0-4 --total-steps 6000 --out runs/seed-study
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.registry import BUILTIN_POLICIES, default_policies, json_object, parse_scenarios

__all__ = ["build_parser", "main", "study_report", "train_seeds"]

DEFAULT_SEEDS = "0-4"


def _anchors(text: str) -> tuple[float, float]:
    """argparse type of ``--curve-anchors``: ``R0,R100`` with ``R100 > R0``."""
    try:
        r0, r100 = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers R0,R100, got {text!r}") from None
    if not r100 > r0:
        raise argparse.ArgumentTypeError(f"R100 must be above R0, got {text!r}")
    return r0, r100


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m agents.seed_study``."""
    p = argparse.ArgumentParser(
        prog="python -m agents.seed_study",
        description="Train PPO with K seeds at one budget, benchmark the models beside the baselines, and "
        "write the seed table, the tails, paired-vs-best with the probability of improvement and the "
        "learning curves.",
    )
    p.add_argument(
        "--seeds", default=DEFAULT_SEEDS, help='training seeds, e.g. "0-4" or "0,3,7" (default 0-4)'
    )
    p.add_argument(
        "--total-steps",
        type=int,
        default=None,
        help="sample budget per seed: environment steps (passages) (default: n_timesteps of the file)",
    )
    p.add_argument("--out", type=Path, default=Path("runs/seed-study"), help="output folder")
    p.add_argument("--env-kwargs", type=json_object, default=None, help="JSON dict of env kwargs")
    p.add_argument("--hyperparams", type=Path, default=None, help="rl-zoo3 YAML file for train.py")
    p.add_argument("--n-envs", type=int, default=None, help="parallel training envs (train.py --n-envs)")
    p.add_argument(
        "--action-set",
        type=Path,
        default=None,
        metavar="FILE",
        help="train.py --action-set (PPO over a reduced discrete action set, e.g. a fitted report.json)",
    )
    p.add_argument("--eval-freq", type=int, default=None, help="train.py --eval-freq (learning-curve points)")
    p.add_argument("--eval-episodes", type=int, default=None, help="train.py --eval-episodes")
    p.add_argument(
        "--baselines",
        default=None,
        help=f"benchmark policies beside the models, from {','.join(BUILTIN_POLICIES)} (default: all that "
        "exist for the env arguments)",
    )
    p.add_argument(
        "--scenarios", default=None, help='test scenarios, e.g. "0-199" (default: the whole split)'
    )
    p.add_argument(
        "--oracle-scenarios", default=None, help="the oracle's scenarios (a subset of --scenarios)"
    )
    p.add_argument(
        "--fitted",
        action="append",
        default=[],
        metavar="POLICY.json",
        help="a fitted baseline (agents.fitted) benchmarked beside the built-in ones and counted among the "
        "baselines of paired-vs-best (repeatable)",
    )
    p.add_argument("--n-workers", type=int, default=2, help="benchmark worker processes")
    p.add_argument("--no-reference", action="store_true", help="evaluate the baselines live")
    p.add_argument(
        "--curve-anchors",
        type=_anchors,
        default=None,
        metavar="R0,R100",
        help="mean validation returns of do-nothing and oracle on the evaluation scenarios: the curves are "
        "then normalised as the benchmark's score",
    )
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--n-resamples", type=int, default=10_000, help="bootstrap resamples")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    return p


def _trained(run_dir: Path, seed: int) -> bool:
    """``run_dir`` holds a finished run (``final_model.zip`` and ``config.yml``) of training seed ``seed``."""
    import yaml

    cfg = run_dir / "config.yml"
    if not ((run_dir / "final_model.zip").is_file() and cfg.is_file()):
        return False
    try:
        c = yaml.safe_load(cfg.read_text(encoding="utf-8"))
    except yaml.YAMLError:
        return False
    return isinstance(c, dict) and c.get("seed") == seed


def train_seeds(
    seeds: Sequence[int],
    out: Path,
    train_args: Sequence[str],
    *,
    train_main: Callable[[list[str]], int] | None = None,
    log=print,
) -> list[Path]:
    """Train one run per seed into ``out/<seed>`` (skipping finished runs of that seed); the final models.

    Raises
    ------
    RuntimeError
        A training run failed (its exit code is named).
    """
    if train_main is None:
        from agents.train import main as train_main
    models = []
    for s in seeds:
        run = Path(out) / str(s)
        if _trained(run, s):
            log(f"seed {s}: {run} already holds a finished run of this seed; not trained again")
        else:
            argv = ["--seed", str(s), "--out", str(run), *train_args]
            if run.exists() and any(run.iterdir()):
                argv.append("--overwrite")  # an unfinished run of this study: replaced
            log(f"seed {s}: training into {run} ...")
            rc = train_main(argv)
            if rc != 0:
                raise RuntimeError(f"training seed {s} failed (exit code {rc}); see the messages above")
        models.append(run / "final_model.zip")
    return models


def study_report(
    records,
    *,
    limits: Mapping[str, float],
    groups: Mapping[str, Sequence[str]],
    baselines: Sequence[str],
    run_dirs: Sequence[Path] = (),
    out: Path,
    anchors: tuple[float, float] | None = None,
    seed: int = 0,
    n_resamples: int = 10_000,
    plot: bool = True,
) -> dict[str, Any]:
    """Aggregate a benchmark's records into the study's tables and curves; write them into ``out``.

    ``records`` are the benchmark's episodes (the oracle's on its subset); the seed table and the paired
    comparison use the scenarios every non-oracle policy shares, the score the oracle's subset. With no
    ``groups`` (e.g. single models) there is no seed table; the tails and paired-vs-best remain.
    """
    import numpy as np

    from agents import protocol as P
    from tbi_env._io import atomic_write_text

    recs = list(records)
    main = [r for r in recs if r.policy != "oracle"]
    oset = {r.scenario for r in recs if r.policy == "oracle"}
    sub = [r for r in recs if r.scenario in oset]
    base = [b for b in baselines if b != "oracle" and any(r.policy == b for r in main)]
    report: dict[str, Any] = {
        "groups": {m: list(ps) for m, ps in groups.items()},
        "seeds": P.seed_table(main, groups, seed=seed, n_resamples=n_resamples) if groups else None,
        "seeds_oracle_subset": (
            P.seed_table(sub, groups, seed=seed, n_resamples=n_resamples) if sub and groups else None
        ),
        "tails": P.tail_table(main, limits, seed=seed, n_resamples=n_resamples),
        "paired_vs_best": (
            P.paired_vs_best(main, baselines=base, groups=groups or None, seed=seed, n_resamples=n_resamples)
            if base
            else None
        ),
    }
    n_main = len({r.scenario for r in main})
    parts = []
    if report["seeds"]:
        parts.append(f"Training seeds ({n_main} scenarios):\n\n" + P.format_seed_table(report["seeds"]))
    if report["seeds_oracle_subset"]:
        parts.append(
            f"Training seeds on the oracle subset ({len(oset)} scenarios, with the normalised score):\n\n"
            + P.format_seed_table(report["seeds_oracle_subset"])
        )
    parts.append("Tails:\n\n" + P.format_tail_table(report["tails"]))
    if report["paired_vs_best"]:
        parts.append(P.format_paired_vs_best(report["paired_vs_best"]))
    curves = [P.read_run(d) for d in run_dirs if (Path(d) / "eval" / "evaluations.npz").is_file()]
    if curves:
        aggs = [P.aggregate_curves(curves, x="steps", anchors=anchors)]
        P.write_curves_csv(aggs[0], out / "curves_steps.csv")
        if all(np.isfinite(c.wall_s).any() for c in curves):  # every run has wall times (Monitor CSVs)
            aggs.append(P.aggregate_curves(curves, x="wall", anchors=anchors))
            P.write_curves_csv(aggs[1], out / "curves_wall.csv")
        atomic_write_text(out / "curves.json", json.dumps(aggs, indent=1))
        if plot:
            P.plot_curves(aggs, out / "curves.png")
        report["curves"] = aggs
        parts.append(
            f"Learning curves of {len(curves)} runs: curves_steps.csv, curves_wall.csv, curves.json"
            + (", curves.png" if plot else "")
        )
    report["table"] = "\n\n".join(parts)
    atomic_write_text(out / "protocol.md", report["table"] + "\n")
    atomic_write_text(out / "protocol.json", json.dumps(report, indent=1, default=str))
    return report


def run_from_args(args, *, train_main=None, run_benchmark=None, log=None) -> int:
    """Run the study from parsed arguments (:func:`build_parser`)."""
    from agents.evaluation import read_csv

    log = log or (lambda m: print(m, file=sys.stderr))
    seeds = parse_scenarios(args.seeds, name="--seeds")
    if not seeds:
        raise ValueError(f"--seeds: no seed in {args.seeds!r}")
    baselines = (
        list(default_policies(args.env_kwargs))
        if args.baselines is None
        else [b.strip() for b in args.baselines.split(",") if b.strip()]
    )
    bad = [b for b in baselines if b not in BUILTIN_POLICIES]
    if bad:
        raise ValueError(f"--baselines: unknown policies {bad}; choose from {BUILTIN_POLICIES}")
    if args.n_resamples < 100:
        raise ValueError(f"--n-resamples must be >= 100, got {args.n_resamples}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    scen = None if args.scenarios is None else parse_scenarios(args.scenarios)
    oscen = None if args.oracle_scenarios is None else parse_scenarios(args.oracle_scenarios)
    train_args = ["--no-progress"]
    for flag, v in (
        ("--total-steps", args.total_steps),
        ("--hyperparams", args.hyperparams),
        ("--n-envs", args.n_envs),
        ("--action-set", args.action_set),
        ("--eval-freq", args.eval_freq),
        ("--eval-episodes", args.eval_episodes),
    ):
        if v is not None:
            train_args += [flag, str(v)]
    if args.env_kwargs is not None:
        train_args += ["--env-kwargs", json.dumps(args.env_kwargs)]
    out = Path(args.out)
    models = train_seeds(seeds, out, train_args, train_main=train_main, log=log)
    if run_benchmark is None:
        from agents.benchmark import run_benchmark
    summary = run_benchmark(
        policies=baselines,
        ppo=[str(m) for m in models],
        fitted=[str(f) for f in args.fitted],
        scenarios=scen,
        oracle_scenarios=oscen,
        env_kwargs=args.env_kwargs,
        out=out / "benchmark",
        n_workers=args.n_workers,
        reference=not args.no_reference,
        seed=args.seed,
        plot=not args.no_plot,
        progress=not args.no_progress,
        log=log,
    )
    records = read_csv(out / "benchmark" / "episodes.csv")
    names = [f"ppo:{m.parent.name}/{m.stem}" for m in models]  # agents.evaluation.SB3Policy's names
    report = study_report(
        records,
        limits=summary["meta"]["limits"],
        groups={"ppo": names},
        baselines=baselines + list(summary["meta"].get("fitted", [])),
        run_dirs=[m.parent for m in models],
        out=out,
        anchors=args.curve_anchors,
        seed=args.seed,
        n_resamples=args.n_resamples,
        plot=not args.no_plot,
    )
    print(report["table"])
    print(f"\nseed study of {len(seeds)} seeds: tables and curves in {out}")
    return 0


def main(argv=None) -> int:
    """``python -m agents.seed_study``; 0 on success, 2 for a bad argument or a failed step."""
    args = build_parser().parse_args(argv)
    try:
        return run_from_args(args)
    except (ValueError, TypeError, OSError, RuntimeError) as exc:
        print(f"agents.seed_study: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
