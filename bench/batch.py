"""Benchmark: batched passages (``tbi_env.simulate_batch``) against one ``tbi_env.simulate`` after the other.

The workload is exactly the env's: the passages of ``TrackMaintenance-v0`` (``--model``, the env's time
step, 5e-4 s by default) of ``--pool`` distinct validation scenarios with random actions, taken from the
env's own ``passage_profile(action)`` and ``passage_kwargs()``; a batch of B passages cycles through the
pool. Measured, and printed as JSON (``--out file.json`` writes it to a file instead):

* passages per second **per core**: ``simulate_batch(..., n_threads=1)`` for every B in ``--batch`` against
  the single-passage ``simulate`` of the same passages in the same run (``ratio``);
* thread scaling: ``n_threads=2`` against ``n_threads=1`` for every B in ``--thread-batch``;
* env steps per second through the native vector env (``gym.make_vec(...,
  vectorization_mode="vector_entry_point")``, ``n_threads=2``, same-step autoreset so that every step
  solves a passage) for N in ``--vector-envs``, against SB3 ``SubprocVecEnv`` with 2 workers of the scalar
  env (skipped, with a note, when ``tbi_env/envs/vector.py`` does not exist);
* memory per lane: the peak RSS growth from a batch of 1 to a batch of max(B), per added lane, in a fresh
  process (it includes the lanes' result histories), and the batched state's bytes if the backend reports
  them (``PassageResult.info["lane_state_bytes"]``);
* the first call in a fresh process (compiles the kernels if numba's on-disk cache is empty), on its own.

Timings are best of ``--repeat`` (wall and process-CPU seconds); BLAS/OpenMP pools are limited to one
thread. The targets are printed as PASS/FAIL lines on stderr (≥ 3× passages/s per core at B ≥ 16, ≥ 1.8×
from 1 to 2 threads, vector env ≥ 4× SubprocVecEnv); no test asserts them.

    python bench/batch.py                       # paper model, B = 1, 8, 16, 32, 64
    python bench/batch.py --quick --model small # CI-size smoke run
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "2")  # n_threads = 2 needs two numba threads

from tbi_env._threads import single_threaded  # noqa: E402

single_threaded(override=True, torch=False)  # one BLAS/OpenMP thread, here and in subprocesses

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ENV_ID = "tbi_env/TrackMaintenance-v0"
VECTOR_MODULE = Path(__file__).resolve().parents[1] / "tbi_env" / "envs" / "vector.py"
TARGETS = {
    "batch_per_core_ratio_min_at_B16": 3.0,
    "two_thread_scaling_min": 1.8,
    "vector_vs_subproc_min": 4.0,
}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _time(fn, repeat: int) -> tuple[float, float]:
    """Best wall and thread-CPU seconds of ``repeat`` calls of ``fn`` [s]."""
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(max(1, int(repeat))):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best_wall, best_cpu


def env_passages(model: str, n: int, *, seed: int = 0, split: str = "validation") -> list[dict]:
    """The env's passages of scenarios 0 .. n-1 of ``split`` with random actions: dicts of
    ``tbi_env.simulate`` keyword arguments (``irregularity`` = ``passage_profile(action)`` and
    ``passage_kwargs()``, i.e. exactly what ``env.step`` solves)."""
    import gymnasium as gym

    import tbi_env  # noqa: F401  (registration)

    env = gym.make(ENV_ID, model=model)
    rng = np.random.default_rng(seed)
    u = env.unwrapped
    out = []
    try:
        for k in range(int(n)):
            env.reset(options={"scenario": k, "split": split})
            a = rng.integers(0, 3, size=u.n_bands)
            out.append({"irregularity": u.passage_profile(a), **u.passage_kwargs()})
    finally:
        env.close()
    return out


def _cycle(pool: list[dict], b: int) -> list[dict]:
    return [pool[i % len(pool)] for i in range(int(b))]


def _probe(args) -> int:
    """Fresh-process part: first call (compile) and the peak RSS growth per lane; prints JSON."""
    import tbi_env

    warnings.simplefilter("ignore")
    b_max = max(args.batch)
    pool = env_passages(args.model, min(args.pool, b_max))
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    res = tbi_env.simulate_batch(_cycle(pool, 1), n_threads=1, errors="raise")
    first = time.perf_counter() - t0
    rss1 = _rss_mb()
    del res
    res = tbi_env.simulate_batch(_cycle(pool, b_max), n_threads=1, errors="raise")
    rss2 = _rss_mb()
    state = res[0].info.get("lane_state_bytes") if isinstance(getattr(res[0], "info", None), dict) else None
    print(
        json.dumps(
            {
                "first_call_s": first,
                "rss_before_mb": rss0,
                "rss_after_first_mb": rss1,
                "rss_after_batch_mb": rss2,
                "batch": b_max,
                "lane_state_bytes": state,
            }
        )
    )
    return 0


def _subproc_steps(model: str, n_steps: int, seed: int) -> dict:
    """SB3 SubprocVecEnv, 2 workers of the scalar env: env steps per second."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make(i):
        def _f():
            import tbi_env  # noqa: F401

            return gym.make(ENV_ID, model=model)

        return _f

    method = (
        "forkserver" if "forkserver" in __import__("multiprocessing").get_all_start_methods() else "spawn"
    )
    vec = SubprocVecEnv([make(i) for i in range(2)], start_method=method)
    try:
        vec.seed(seed)
        vec.reset()
        rng = np.random.default_rng(seed)
        nb = vec.action_space.nvec.size
        vec.step(rng.integers(0, 3, size=(2, nb)))  # warm-up (kernel load, assembly)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            vec.step(rng.integers(0, 3, size=(2, nb)))
        wall = time.perf_counter() - t0
    finally:
        vec.close()
    return {
        "workers": 2,
        "num_envs": 2,
        "steps": 2 * n_steps,
        "wall_s": wall,
        "env_steps_per_s": 2 * n_steps / wall,
    }


def _vector_steps(model: str, n_envs: int, n_steps: int, seed: int, n_threads: int) -> dict:
    """The native vector env: env steps per second (same-step autoreset: every step solves a passage)."""
    import gymnasium as gym

    import tbi_env  # noqa: F401

    vec = gym.make_vec(
        ENV_ID,
        num_envs=int(n_envs),
        vectorization_mode="vector_entry_point",
        model=model,
        n_threads=int(n_threads),
        autoreset_mode="SameStep",
    )
    try:
        vec.reset(seed=seed)
        rng = np.random.default_rng(seed)
        shape = vec.action_space.shape
        vec.step(rng.integers(0, 3, size=shape))  # warm-up
        t0 = time.perf_counter()
        for _ in range(n_steps):
            vec.step(rng.integers(0, 3, size=shape))
        wall = time.perf_counter() - t0
    finally:
        vec.close()
    steps = int(n_envs) * n_steps
    return {
        "num_envs": int(n_envs),
        "n_threads": int(n_threads),
        "steps": steps,
        "wall_s": wall,
        "env_steps_per_s": steps / wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="paper", help="model of the env (paper, small or a TOML path)")
    ap.add_argument(
        "--batch",
        type=lambda s: [int(v) for v in s.split(",")],
        default=[1, 8, 16, 32, 64],
        help="batch sizes B, comma separated (default 1,8,16,32,64)",
    )
    ap.add_argument(
        "--thread-batch",
        type=lambda s: [int(v) for v in s.split(",")],
        default=[16, 32, 64],
        help="batch sizes of the 1 -> 2 thread scaling (default 16,32,64)",
    )
    ap.add_argument(
        "--vector-envs",
        type=lambda s: [int(v) for v in s.split(",")],
        default=[2, 8, 16, 32],
        help="sub-envs N of the native vector env (default 2,8,16,32)",
    )
    ap.add_argument("--vector-steps", type=int, default=2, help="timed vector steps per measurement")
    ap.add_argument("--pool", type=int, default=16, help="distinct scenarios (passages) of the workload")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--quick",
        action="store_true",
        help="CI-size smoke run: B = 1,4; threads at B = 4; N = 2; pool 4; one repeat",
    )
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here instead of stdout")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)  # the fresh-process part
    args = ap.parse_args(argv)
    if args.quick:
        args.batch, args.thread_batch, args.vector_envs = [1, 4], [4], [2]
        args.pool, args.repeat, args.vector_steps = 4, 1, 1
    for name in ("batch", "thread_batch", "vector_envs"):
        if not getattr(args, name) or min(getattr(args, name)) < 1:
            ap.error(f"--{name.replace('_', '-')}: expected positive integers")
    if args.pool < 1 or args.repeat < 1 or args.vector_steps < 1:
        ap.error("--pool, --repeat and --vector-steps must be >= 1")
    if args.probe:
        return _probe(args)

    import tbi_env

    warnings.simplefilter("ignore")
    out: dict = {
        "benchmark": "batch",
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "cpus_usable": len(os.sched_getaffinity(0)),
            "numba_num_threads": os.environ.get("NUMBA_NUM_THREADS"),
        },
        "model": args.model,
        "quick": bool(args.quick),
        "repeat": args.repeat,
    }
    # first call and memory per lane in a fresh process (LLVM's compile peak is not a lane's memory)
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--probe",
        "--model",
        args.model,
        "--batch",
        ",".join(map(str, args.batch)),
        "--pool",
        str(args.pool),
    ]
    probe = json.loads(
        subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()[-1]
    )
    b_max = probe["batch"]
    out["first_process_call_s"] = probe["first_call_s"]
    out["memory"] = {
        "peak_rss_after_first_call_mb": probe["rss_after_first_mb"],
        "peak_rss_after_batch_mb": probe["rss_after_batch_mb"],
        "batch": b_max,
        "peak_rss_growth_per_lane_mb": (probe["rss_after_batch_mb"] - probe["rss_after_first_mb"])
        / (b_max - 1)
        if b_max > 1
        else None,
        "lane_state_bytes": probe["lane_state_bytes"],
        "note": "peak RSS growth includes each lane's result histories; lane_state_bytes is null when the "
        "backend does not report its batched state",
    }

    pool = env_passages(args.model, min(args.pool, max(args.batch + args.thread_batch)), seed=args.seed)
    kw0 = {k: v for k, v in pool[0].items() if k != "irregularity"}
    out["workload"] = {
        "passages_distinct": len(pool),
        "dt_s": float(kw0["dt"]),
        "speeds_kmh": [float(p["speed_kmh"]) for p in pool],
        "steps": [],
    }
    # single passages: a warm-up (kernel load, assembly of the (model, dt)), then best of `repeat` per
    # distinct passage (process CPU = one core)
    single_cpu, single_wall = [], []
    for p in pool:
        out["workload"]["steps"].append(int(tbi_env.simulate(**p).info["n_steps"]))
        w, c = _time(lambda p=p: tbi_env.simulate(**p), args.repeat)
        single_wall.append(w)
        single_cpu.append(c)
    out["single_passage_s"] = {
        "wall_mean": float(np.mean(single_wall)),
        "cpu_mean": float(np.mean(single_cpu)),
    }

    rows = []
    for b in args.batch:
        ps = _cycle(pool, b)
        w, c = _time(lambda ps=ps: tbi_env.simulate_batch(ps, n_threads=1, errors="raise"), args.repeat)
        seq_cpu = float(sum(single_cpu[i % len(pool)] for i in range(b)))
        rows.append(
            {
                "B": b,
                "batch_wall_s": w,
                "batch_cpu_s": c,
                "sequential_cpu_s": seq_cpu,
                "passages_per_s_per_core": b / c,
                "sequential_passages_per_s_per_core": b / seq_cpu,
                "ratio": seq_cpu / c,
            }
        )
    out["per_core"] = rows

    scal = []
    for b in args.thread_batch:
        ps = _cycle(pool, b)
        w1, _ = _time(lambda ps=ps: tbi_env.simulate_batch(ps, n_threads=1, errors="raise"), args.repeat)
        w2, _ = _time(lambda ps=ps: tbi_env.simulate_batch(ps, n_threads=2, errors="raise"), args.repeat)
        scal.append({"B": b, "wall_1_thread_s": w1, "wall_2_threads_s": w2, "scaling": w1 / w2})
    out["thread_scaling"] = scal

    if VECTOR_MODULE.is_file():
        sub = _subproc_steps(args.model, args.vector_steps, args.seed)
        vecs = [_vector_steps(args.model, n, args.vector_steps, args.seed, 2) for n in args.vector_envs]
        sub2 = _subproc_steps(args.model, args.vector_steps, args.seed)  # again: the machine's drift
        for v in vecs:
            v["ratio_vs_subproc"] = v["env_steps_per_s"] / sub["env_steps_per_s"]
        out["vector_env"] = {
            "subproc_vec_env": sub,
            "subproc_vec_env_again": sub2,
            "native": vecs,
        }
    else:
        out["vector_env"] = {"skipped": "tbi_env/envs/vector.py does not exist yet"}

    # targets (reported, never asserted by a test)
    checks = []
    big = [r for r in rows if r["B"] >= 16]
    if big:
        worst = min(r["ratio"] for r in big)
        checks.append(
            ("passages/s per core at B >= 16 vs simulate", worst, TARGETS["batch_per_core_ratio_min_at_B16"])
        )
    if scal:
        checks.append(
            ("scaling 1 -> 2 threads", min(s["scaling"] for s in scal), TARGETS["two_thread_scaling_min"])
        )
    if "native" in out["vector_env"]:
        best = max(v["ratio_vs_subproc"] for v in out["vector_env"]["native"])
        checks.append(("vector env vs SubprocVecEnv(2)", best, TARGETS["vector_vs_subproc_min"]))
    out["targets"] = [{"name": n, "value": v, "min": m, "pass": bool(v >= m)} for n, v, m in checks]
    for t in out["targets"]:
        print(
            f"{'PASS' if t['pass'] else 'FAIL'}: {t['name']}: {t['value']:.2f}x (target >= {t['min']:g}x)",
            file=sys.stderr,
        )
    out["peak_rss_mb"] = _rss_mb()
    text = json.dumps(out, indent=2)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
