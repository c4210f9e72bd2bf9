"""Best threshold policy by a documented grid search on the TRAINING scenarios only.

The grid
--------
The :class:`~agents.baselines.ThresholdPolicy` limits (:func:`~agents.baselines.default_limits_mm`) are
scaled by three parameters; every combination is tried:

========================  ===============================================  =============================
parameter                 values                                           meaning
========================  ===============================================  =============================
``scale_tamp``            0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, inf           multiplier on the limits of
                                                                           the tamped bands (inf: never)
``scale_grind``           0.5, 1.0, 2.0, 4.0, inf                          multiplier on the limits of
                                                                           the ground bands
``speed_exponent``        0.0, 0.7, 1.5                                    limit ∝ (300 km/h / V)^p
========================  ===============================================  =============================

120 threshold policies. The parameters follow the env's methods: ``scale_<name>`` for every method
of ``env.unwrapped.maintenance`` (:func:`default_grid`; a method other than grind and tamp gets the
``scale_tamp`` values), so a model with more methods searches a larger grid.
The objective is the mean episode return on the first ``n_scenarios`` scenarios
of the **train** split (the validation split is used for PPO model selection, the test split by
nobody but the benchmark). Ties go to the earlier grid point (the listed order: cheaper, less
treatment first is *not* implied; the order is the table order).

Exact and cheap
---------------
A threshold policy is a deterministic function of the observation, so on a given scenario every grid
point produces one of a few distinct actions. The search therefore (1) resets each training scenario
once to get its observation, (2) computes every grid point's action on every scenario, (3) runs the real
environment once per *distinct* (scenario, action) pair — in parallel — and (4) scores each grid point
from that table. The returns are those of the full environment step (no surrogate), and the cost is the
number of distinct pairs, typically a small multiple of the number of scenarios rather than 120 times it.
With single-passage episodes (the default) each worker runs its pairs' passages through
:func:`tbi_env.simulate_batch` (the env's own ``passage_profile``, ``passage_kwargs`` and
``reward_from_summary``: the returns of ``env.step``, bit for bit).
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines import ObservationLayout, ThresholdPolicy
from tbi_env.envs.maintenance import METHODS

__all__ = [
    "DEFAULT_GRID",
    "GridResult",
    "default_grid",
    "grid_points",
    "grid_search",
    "search_threshold_policy",
    "threshold_policy_from_params",
]

DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "scale_tamp": (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, math.inf),
    "scale_grind": (0.5, 1.0, 2.0, 4.0, math.inf),
    "speed_exponent": (0.0, 0.7, 1.5),
}


def default_grid(methods: Sequence[str] = METHODS) -> dict[str, tuple[float, ...]]:
    """The grid for an env whose action choices are ``methods`` (``("leave", <method names>...)``).

    ``scale_<name>`` for every method: grind and tamp keep their :data:`DEFAULT_GRID` values, any other
    method gets the ``scale_tamp`` values; then ``speed_exponent``. For the default methods this is
    :data:`DEFAULT_GRID` itself (same keys, order and values).
    """
    names = list(methods)[1:]
    scales = {f"scale_{n}": DEFAULT_GRID.get(f"scale_{n}", DEFAULT_GRID["scale_tamp"]) for n in names}
    order = [k for k in DEFAULT_GRID if k in scales] + [k for k in scales if k not in DEFAULT_GRID]
    return {**{k: scales[k] for k in order}, "speed_exponent": DEFAULT_GRID["speed_exponent"]}


def grid_points(grid: Mapping[str, Sequence[float]] = DEFAULT_GRID) -> list[dict[str, float]]:
    """All combinations of the grid, in lexicographic order of the keys as given."""
    keys = list(grid)
    for k in keys:
        if len(grid[k]) == 0:
            raise ValueError(f"grid[{k!r}] must not be empty")
    return [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*(grid[k] for k in keys))]


def threshold_policy_from_params(
    layout: ObservationLayout, limits_mm, methods, params: Mapping[str, float], name: str = "threshold-tuned"
) -> ThresholdPolicy:
    """The threshold policy of one grid point: band *b*'s limit scaled by ``scale_<name of its method>``."""
    names = layout.methods
    unknown = set(params) - {f"scale_{n}" for n in names[1:]} - {"speed_exponent"}
    if unknown:
        raise ValueError(
            f"unknown grid parameter(s) {sorted(unknown)}; valid: "
            f"{sorted([f'scale_{n}' for n in names[1:]] + ['speed_exponent'])}"
        )
    scale = np.array(
        [float(params.get(f"scale_{names[int(m)]}", 1.0)) for m in np.asarray(methods).reshape(-1)],
        dtype=float,
    )
    return ThresholdPolicy(
        layout,
        limits_mm,
        methods,
        scale=scale,
        speed_exponent=float(params.get("speed_exponent", 0.7)),
        name=name,
    )


@dataclass(frozen=True, kw_only=True)
class GridResult:
    """Outcome of a grid search.

    Attributes
    ----------
    best_params : dict
        The chosen grid point.
    best_mean_return : float
        Its mean return on the search scenarios [-].
    table : list of dict
        Every grid point with its mean return, in grid order.
    n_evaluations : int
        Distinct (scenario, action) pairs actually simulated.
    scenarios : list of int
        The train-split scenarios used.
    """

    best_params: dict
    best_mean_return: float
    table: list
    n_evaluations: int
    scenarios: list
    split: str = "train"
    wall_time_s: float = 0.0

    def to_json(self) -> dict:
        def enc(v):
            return "inf" if isinstance(v, float) and math.isinf(v) else v

        return {
            "split": self.split,
            "scenarios": list(self.scenarios),
            "best_params": {k: enc(v) for k, v in self.best_params.items()},
            "best_mean_return": self.best_mean_return,
            "n_evaluations": self.n_evaluations,
            "wall_time_s": self.wall_time_s,
            "table": [{k: enc(v) for k, v in row.items()} for row in self.table],
        }

    @staticmethod
    def from_json(d: Mapping[str, Any]) -> GridResult:
        def dec(v):
            return math.inf if v == "inf" else v

        return GridResult(
            best_params={k: dec(v) for k, v in d["best_params"].items()},
            best_mean_return=float(d["best_mean_return"]),
            table=[{k: dec(v) for k, v in row.items()} for row in d["table"]],
            n_evaluations=int(d["n_evaluations"]),
            scenarios=list(d["scenarios"]),
            split=d.get("split", "train"),
            wall_time_s=float(d.get("wall_time_s", 0.0)),
        )


def grid_search(
    make_policy: Callable[[Mapping[str, float]], Any],
    observations: Mapping[int, np.ndarray],
    evaluate: Callable[[list[tuple[int, tuple[int, ...]]]], list[float]],
    grid: Mapping[str, Sequence[float]] = DEFAULT_GRID,
    *,
    scenarios_label: str = "train",
) -> GridResult:
    """Generic grid search over deterministic observation → action policies.

    Parameters
    ----------
    make_policy : callable
        Grid point (dict) → policy with ``predict``.
    observations : mapping scenario -> observation
        The (first) observation of each search scenario.
    evaluate : callable
        List of distinct ``(scenario, action)`` pairs → list of episode returns (same order).
    grid : mapping
        Parameter name → values.
    """
    t0 = time.perf_counter()
    points = grid_points(grid)
    scen = list(observations)
    if not scen:
        raise ValueError("observations must hold at least one scenario")
    obs = np.stack([np.asarray(observations[k], dtype=np.float32) for k in scen])
    actions_per_point = []
    pairs: dict[tuple[int, tuple[int, ...]], int] = {}
    for p in points:
        acts, _ = make_policy(p).predict(obs, deterministic=True)
        acts = [tuple(int(a) for a in row) for row in np.asarray(acts)]
        actions_per_point.append(acts)
        for k, a in zip(scen, acts, strict=True):
            pairs.setdefault((k, a), len(pairs))
    pair_list = list(pairs)
    returns = np.asarray(evaluate(pair_list), dtype=float)
    if returns.shape != (len(pair_list),) or not np.all(np.isfinite(returns)):
        raise ValueError("evaluate must return one finite return per (scenario, action) pair")
    table = []
    for p, acts in zip(points, actions_per_point, strict=True):
        r = [returns[pairs[(k, a)]] for k, a in zip(scen, acts, strict=True)]
        table.append({**p, "mean_return": float(np.mean(r))})
    best = int(np.argmax([row["mean_return"] for row in table]))  # first maximum wins ties
    return GridResult(
        best_params=dict(points[best]),
        best_mean_return=table[best]["mean_return"],
        table=table,
        n_evaluations=len(pair_list),
        scenarios=scen,
        split=scenarios_label,
        wall_time_s=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------------------------------
# On the real environment
# --------------------------------------------------------------------------------------------------
def _first_observations(env_kwargs, split, scenarios):
    from agents.evaluation import make_eval_env

    env = make_eval_env(env_kwargs)
    try:
        out = {}
        for k in scenarios:
            obs, _ = env.reset(options={"scenario": int(k), "split": split})
            out[int(k)] = obs
        return out
    finally:
        env.close()


#: (scenario, action) pairs per simulate_batch call of the batched route (bounds the full histories held)
PAIRS_PER_BATCH = 32


def _eval_pairs(payload):
    """Episode returns of ``(scenario, action)`` pairs in one env (run in a worker process).

    Single-passage episodes (the default) take the batched route, :func:`_batched_returns`; longer ones
    step the env passage by passage (the track changes between passages)."""
    env_kwargs, split, pairs = payload
    from agents.evaluation import make_eval_env

    env = make_eval_env(env_kwargs)
    try:
        if int(env.unwrapped.passages) == 1:
            return _batched_returns(env, split, pairs)
        return _stepped_returns(env, split, pairs)
    finally:
        env.close()


def _stepped_returns(env, split, pairs) -> list[float]:
    """Returns through ``env.step``: reset to the scenario, the same action every passage until done."""
    out = []
    for k, a in pairs:
        env.reset(options={"scenario": int(k), "split": split})
        ret, done = 0.0, False
        while not done:  # sequential mode: the same action every passage
            _, r, term, trunc, _ = env.step(np.asarray(a, dtype=np.int64))
            ret += float(r)
            done = bool(term or trunc)
        out.append(ret)
    return out


def _batched_returns(env, split, pairs, *, n_threads: int | None = 1) -> list[float]:
    """Returns of single-passage episodes with the passages run through :func:`tbi_env.simulate_batch`.

    For each pair the env is reset to the scenario and gives exactly what its ``step`` would simulate
    (``passage_profile(action)`` and ``passage_kwargs()``); the passages of :data:`PAIRS_PER_BATCH`
    pairs run in one batch (independent; each result equals the single-passage ``tbi_env.simulate``),
    and ``reward_from_summary`` (reset to the scenario again) scores each as ``step`` does — a diverging
    passage as a solver failure. Any other solver error of a batch reruns its pairs through ``env.step``.
    """
    import tbi_env

    u = env.unwrapped
    out: list[float] = []
    for i in range(0, len(pairs), PAIRS_PER_BATCH):
        part = pairs[i : i + PAIRS_PER_BATCH]
        passages = []
        for k, a in part:
            env.reset(options={"scenario": int(k), "split": split})
            passages.append(
                {"irregularity": u.passage_profile(np.asarray(a, dtype=np.int64)), **u.passage_kwargs()}
            )
        try:
            results = tbi_env.simulate_batch(passages, n_threads=n_threads, errors="return")
        except (FloatingPointError, ArithmeticError, np.linalg.LinAlgError):
            out.extend(_stepped_returns(env, split, part))
            continue
        del passages
        for (k, a), res in zip(part, results, strict=True):
            env.reset(options={"scenario": int(k), "split": split})
            summary = u.step_summary(res)  # as step scores it (v1: the standard metrics joined)
            out.append(float(u.reward_from_summary(summary, np.asarray(a, dtype=np.int64))[0]))
    return out


def search_threshold_policy(
    layout: ObservationLayout,
    limits_mm,
    methods,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    scenarios: Sequence[int] = range(32),
    grid: Mapping[str, Sequence[float]] | None = None,
    n_workers: int = 2,
    split: str = "train",
    executor=None,
    progress: bool = False,
) -> GridResult:
    """Grid search of the threshold policy on the real environment (train split by default).

    With ``passages > 1`` an evaluated pair applies the first-passage action at every passage, which is
    what a threshold policy does only approximately (its observation changes); the search is exact for
    the default single-passage episodes. ``grid=None``: :func:`default_grid` of the layout's methods.

    The distinct (scenario, action) pairs run as independent tasks on ``executor``
    (:mod:`tbi_env.executor`; default a local pool of ``n_workers``), each task a fixed slice of the pairs
    in their grid order with the stable id of its pairs; the returns do not depend on the executor.
    """
    if split == "test":
        raise ValueError("split: the grid search must never use the test split")
    from agents.evaluation import set_single_thread

    set_single_thread()
    env_kwargs = dict(env_kwargs or {})
    grid = default_grid(layout.methods) if grid is None else grid
    obs = _first_observations(env_kwargs, split, scenarios)

    def evaluate(pairs):
        from tbi_env.executor import make_executor, run_tasks

        n_par = int(n_workers) if executor is None else executor.n_workers
        n_chunks = 1 if n_par <= 1 or len(pairs) < 2 else n_par * 4
        chunks = [c for c in (pairs[i::n_chunks] for i in range(n_chunks)) if c]
        tasks = {
            ";".join(f"{k}:{''.join(map(str, a))}" for k, a in c): (env_kwargs, split, c) for c in chunks
        }
        own = executor is None
        ex = make_executor(None, int(n_workers)) if own else executor
        try:
            outs = run_tasks(
                ex,
                _eval_pairs,
                tasks,
                weights={t: len(v[2]) for t, v in tasks.items()},
                progress=progress,
                desc="grid search",
                unit="passage",
            )
        finally:
            if own:
                ex.close()
        res = {}
        for tid, (_, _, c) in tasks.items():
            res.update(dict(zip(c, outs[tid], strict=True)))
        return [res[p] for p in pairs]

    return grid_search(
        lambda p: threshold_policy_from_params(layout, limits_mm, methods, p),
        obs,
        evaluate,
        grid,
        scenarios_label=split,
    )


def save_result(result: GridResult, path) -> Path:
    """Write the grid-search result as JSON (atomically: temporary file + rename)."""
    from tbi_env._io import atomic_write_text

    return atomic_write_text(path, json.dumps(result.to_json(), indent=1))


def load_result(path) -> GridResult:
    """Read a result written by :func:`save_result`."""
    return GridResult.from_json(json.loads(Path(path).read_text()))


def main(argv=None) -> int:
    """``python -m agents.grid_search``: the threshold grid search on the train split, its result as JSON."""
    import argparse
    import sys

    from agents.evaluation import make_eval_env, set_single_thread
    from agents.registry import DEFAULT_GRID_SCENARIOS, json_object
    from tbi_env.envs import scenarios as sc
    from tbi_env.executor import add_ray_argument, check_ray_argument, make_executor

    set_single_thread()
    ap = argparse.ArgumentParser(prog="python -m agents.grid_search", description=__doc__.splitlines()[0])
    ap.add_argument("--env-kwargs", type=json_object, default=None, help="JSON dict of env kwargs")
    ap.add_argument(
        "--grid-scenarios",
        type=int,
        default=DEFAULT_GRID_SCENARIOS,
        help="train scenarios 0 .. N-1 of the search",
    )
    ap.add_argument("--n-workers", type=int, default=2, help="worker processes")
    add_ray_argument(ap)
    ap.add_argument("--out", type=Path, default=None, help="write the result (JSON) here")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        check_ray_argument("--ray", args.ray)
        n_train = sc.n_scenarios("train")
        if not 1 <= args.grid_scenarios <= n_train:
            raise ValueError(f"--grid-scenarios must be in 1..{n_train}, got {args.grid_scenarios}")
        if not 1 <= args.n_workers <= 256:
            raise ValueError(f"--n-workers must be in 1..256, got {args.n_workers}")
        from agents import baselines as B

        env = make_eval_env(args.env_kwargs)
        try:
            d = B.env_policy_defaults(env)
        finally:
            env.close()
        with make_executor(args.ray, args.n_workers) as ex:
            res = search_threshold_policy(
                d["layout"],
                d["limits_mm"],
                d["methods"],
                env_kwargs=args.env_kwargs,
                scenarios=range(args.grid_scenarios),
                executor=ex,
                progress=not args.no_progress,
            )
        if args.out is not None:
            save_result(res, args.out)
    except (ValueError, TypeError, OSError, ImportError) as exc:
        print(f"agents.grid_search: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"best {res.to_json()['best_params']} (mean train return {res.best_mean_return:.3f}; "
        f"{res.n_evaluations} distinct passages on {len(res.scenarios)} train scenarios, "
        f"{res.wall_time_s:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
