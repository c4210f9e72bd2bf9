"""Benchmark: the oracle's linear solves and a full-feedback scenario, per scenario, on one core.

For ``--scenarios`` of ``--split`` (default: train 10000-10007 of ``TrackMaintenance-v1``, ``--env-kwargs``
for another env) it times, in one run on the same machine:

* ``agents.oracle.band_responses(env, off_bridge=True)`` — the linear solves of the oracle's search — with
  the treatments that change nothing skipped (the default) against ``skip_unchanged=False`` (every one of the
  ``2 + (K - 1) n`` solves), the two alternating per scenario; the responses are checked byte-identical;
* ``agents.full_feedback.scenario_feedback`` (the whole search: what ``python -m agents.full_feedback``
  spends per scenario and worker).

Printed as JSON (``--out file.json`` writes it to a file instead): per scenario the solves made and the
seconds, and the totals with the ratio. The target (PASS/FAIL on stderr; no test asserts it): skipping
makes the linear part at least 1.2x faster on v1's train scenarios, where a third of the treatments meet a
band already at its quality floor. BLAS/OpenMP pools are limited to one thread.

    python bench/oracle.py                          # v1, train 10000-10007
    python bench/oracle.py --env-kwargs '{}' --scenarios 0-3
"""

from __future__ import annotations

from tbi_env._threads import single_threaded

single_threaded(override=True, torch=False)

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

TARGET_RATIO_MIN = 1.2


def main(argv=None) -> int:
    from agents.evaluation import make_eval_env
    from agents.full_feedback import scenario_feedback
    from agents.oracle import band_responses
    from agents.registry import json_object, parse_scenarios

    p = argparse.ArgumentParser(prog="python bench/oracle.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--env-kwargs", type=json_object, default={"version": 1}, help="JSON env kwargs")
    p.add_argument("--split", default="train")
    p.add_argument("--scenarios", type=parse_scenarios, default=parse_scenarios("10000-10007"))
    p.add_argument("--out", default=None, help="write the JSON here instead of stdout")
    a = p.parse_args(argv)

    env = make_eval_env(a.env_kwargs)
    env.reset(options={"scenario": int(a.scenarios[0]), "split": a.split})
    band_responses(env, off_bridge=True)  # compile / warm the kernels outside the timings
    rows = []
    for k in a.scenarios:
        env.reset(options={"scenario": int(k), "split": a.split})
        row: dict = {"scenario": int(k)}
        out = {}
        for skip in (False, True):
            t = time.perf_counter()
            br = band_responses(env, off_bridge=True, skip_unchanged=skip)
            row["linear_s_skip" if skip else "linear_s_all"] = time.perf_counter() - t
            row["solves_skip" if skip else "solves_all"] = br.n_linear_solves
            out[skip] = br
        if out[True].delta.tobytes() != out[False].delta.tobytes():
            raise RuntimeError(f"scenario {k}: the skipped solves changed the responses")
        t = time.perf_counter()
        scenario_feedback(env, a.split, int(k))
        row["full_feedback_s"] = time.perf_counter() - t
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)

    def total(key):
        return float(sum(r[key] for r in rows))

    res = {
        "env_kwargs": a.env_kwargs,
        "split": a.split,
        "scenarios": [int(k) for k in a.scenarios],
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
        },
        "rows": rows,
        "solves_per_scenario_all": total("solves_all") / len(rows),
        "solves_per_scenario_skip": total("solves_skip") / len(rows),
        "linear_s_per_scenario_all": total("linear_s_all") / len(rows),
        "linear_s_per_scenario_skip": total("linear_s_skip") / len(rows),
        "linear_ratio": total("linear_s_all") / total("linear_s_skip"),
        "full_feedback_s_per_scenario": total("full_feedback_s") / len(rows),
    }
    text = json.dumps(res, indent=2)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    ok = res["linear_ratio"] >= TARGET_RATIO_MIN
    print(
        f"{'PASS' if ok else 'FAIL'}: linear solves {res['linear_ratio']:.2f}x faster with the unchanged "
        f"treatments skipped (target >= {TARGET_RATIO_MIN}x)",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
