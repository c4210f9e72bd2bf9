"""Benchmark: how far lane batching can speed a passage up on this CPU, measured from its parts.

``bench/batch.py`` measures what ``simulate_batch`` gains per core; this script measures *why*, in two
independent ways, on the env's passages (``--model``, the env's time step):

1. **The structure part alone** (the effective load with the first forward sweep, and the last backward
   sweep fused with the Newmark update: the block-tridiagonal work of a step that the lanes share).
   The lane functions of :mod:`tbi_env.physics._generated_lanes` on LANES passages at once against the
   single-passage functions LANES times, on the same arrays sizes, for a short integration window
   (``--short-window`` blocks: the vectors fit in L2) and the full model. ``lanes / single`` is how many
   single passages' structure work one lane step costs: LANES would mean no gain, 1 a perfect LANES-fold
   gain.
2. **A decomposition of whole passages**: one passage solved alone (``simulate``: time ``T_1``), and the
   same passage in one lane group of 3 and of LANES lanes (``simulate_batch(..., grouping="lanes",
   n_threads=1)``: ``T_3``, ``T_L``). A lane group costs ``S + k P`` for k lanes (S: the shared structure
   part, P: the per-passage part — wheels, contact problem, train, records — which runs lane by lane), so
   ``P = (T_L - T_3) / (LANES - 3)``, ``S = T_3 - 3 P``; the single passage's own structure part is
   ``s = T_1 - P``. Printed: the per-passage share ``P / T_1`` of a passage, the measured per-core ratio
   ``LANES T_1 / T_L``, and the **ceiling** ``T_1 / P``: the per-core ratio if the lanes' structure
   part cost nothing at all.

Process CPU seconds (one thread), best of ``--repeat``; prints JSON. No test asserts any of it.

    python bench/lanes_ceiling.py                  # paper model
    python bench/lanes_ceiling.py --model small    # quick
"""

from __future__ import annotations

from tbi_env._threads import single_threaded

single_threaded(override=True, torch=False)

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _cpu(fn, repeat: int) -> float:
    """Best process-CPU seconds of ``repeat`` calls of ``fn`` [s]."""
    best = float("inf")
    for _ in range(max(1, int(repeat))):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def structure_part(model: str, short_window: int, n_calls: int, repeat: int) -> dict:
    """Seconds per step of the structure part, LANES lanes at once vs the single-passage code LANES times."""
    import gymnasium as gym
    from numba import njit

    import tbi_env  # noqa: F401
    from tbi_env.physics import solver
    from tbi_env.physics._generated_lanes import LANES, rhs_forward_lanes, sweep_backward_update_lanes
    from tbi_env.physics._generated_rhs import rhs_forward
    from tbi_env.physics.batched import _entries
    from tbi_env.physics.kernel import _slp_vectorize
    from tbi_env.physics.linalg import sweep_backward_update

    env = gym.make("tbi_env/TrackMaintenance-v0", model=model)
    u = env.unwrapped
    asm = solver.assembled(u._model_cfg, u._dt)
    env.close()
    sm = asm.sm
    f, _ = solver.factor_track(asm, True)
    NZ, nzr = _entries(asm)
    nb = sm.layout.n_blocks
    ns = nb * 4 + 8
    with _slp_vectorize():  # the kernels' own compile flag (numba leaves SLP off by default)

        @njit
        def single_steps(n, TM, TC, segs, FW, FD, narrow, w1, w2, fx, bs, y, uu, v, a, coef, hi):
            for _ in range(n):
                rhs_forward(TM, TC, segs, FW, narrow, w1, w2, fx, bs, y, 0, hi)
                sweep_backward_update(FD, narrow, y, uu, v, a, w1, w2, coef, 0, hi)

        @njit
        def lane_steps(n, NZ, nzr, segs, FW, FD, narrow, w1, w2, fx, bs, y, uu, v, a, coef, hi, hil):
            for _ in range(n):
                rhs_forward_lanes(NZ, nzr, segs, FW, narrow, w1, w2, fx, False, bs, y, hi)
                sweep_backward_update_lanes(FD, narrow, y, uu, v, a, w1, w2, coef, hi, hil)

        def vecs(m):  # zero states: they stay zero (no subnormal or non-finite slow paths), and the
            return [np.zeros(m) for _ in range(8)]  # timing of these branch-free loops is data-free

        rows = []
        for hi in sorted({min(int(short_window), nb) - 1, nb - 1}):
            hil = np.full(LANES, hi, dtype=np.int64)
            s_args = (sm.TM, sm.TC, f.segs, f.FW, f.FD, f.narrow, *vecs(ns), f.coef, hi)
            l_args = (NZ, nzr, f.segs, f.FW, f.FD, f.narrow, *vecs(ns * LANES), f.coef, hi, hil)
            single_steps(1, *s_args)  # compile
            lane_steps(1, *l_args)
            ts = _cpu(lambda s_args=s_args: single_steps(n_calls, *s_args), repeat) / n_calls
            tl = _cpu(lambda l_args=l_args: lane_steps(n_calls, *l_args), repeat) / n_calls
            rows.append(
                {
                    "blocks": hi + 1,
                    "lane_vector_kib": ns * LANES * 8 / 1024 * (hi + 1) / nb,
                    "single_step_us": ts * 1e6,
                    "lanes_step_us": tl * 1e6,
                    "lanes_over_single": tl / ts,
                    "gain": LANES * ts / tl,
                }
            )
    return {"lanes": LANES, "blocks_model": nb, "rows": rows}


def decomposition(model: str, n_passages: int, repeat: int) -> dict:
    """S, P and s of whole passages from one passage alone and in lane groups of 3 and LANES."""
    from batch import env_passages

    import tbi_env
    from tbi_env.physics.batched import LANES

    rows = []
    for p in env_passages(model, n_passages):
        tbi_env.simulate(**p)  # warm-up: kernel load, assembly
        tbi_env.simulate_batch([p] * 3, n_threads=1, grouping="lanes")  # the lane kernel's load
        t1 = _cpu(lambda p=p: tbi_env.simulate(**p), repeat)
        t3 = _cpu(lambda p=p: tbi_env.simulate_batch([p] * 3, n_threads=1, grouping="lanes"), repeat)
        tl = _cpu(lambda p=p: tbi_env.simulate_batch([p] * LANES, n_threads=1, grouping="lanes"), repeat)
        per = (tl - t3) / (LANES - 3)
        rows.append(
            {
                "speed_kmh": float(p["speed_kmh"]),
                "T_1_s": t1,
                "T_3_s": t3,
                f"T_{LANES}_s": tl,
                "P_s": per,
                "S_s": t3 - 3 * per,
                "s_s": t1 - per,
                "per_passage_share": per / t1,
                "ratio_per_core": LANES * t1 / tl,
                "ceiling_free_structure": t1 / per,
            }
        )
    keys = ("per_passage_share", "ratio_per_core", "ceiling_free_structure")
    return {"rows": rows, "mean": {k: float(np.mean([r[k] for r in rows])) for k in keys}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="paper", help="model of the env (paper, small or a TOML path)")
    ap.add_argument("--short-window", type=int, default=100, help="blocks of the short window")
    ap.add_argument("--calls", type=int, default=400, help="structure steps per timing")
    ap.add_argument("--passages", type=int, default=3, help="passages of the decomposition")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here instead of stdout")
    args = ap.parse_args(argv)
    for name in ("short_window", "calls", "passages", "repeat"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    warnings.simplefilter("ignore")
    out = {
        "benchmark": "lanes_ceiling",
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
        },
        "model": args.model,
        "structure_part": structure_part(args.model, args.short_window, args.calls, args.repeat),
        "decomposition": decomposition(args.model, args.passages, args.repeat),
    }
    text = json.dumps(out, indent=2)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
