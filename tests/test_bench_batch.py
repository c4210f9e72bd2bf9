"""bench/batch.py runs (``--quick``, small model) and writes its JSON; no timing is asserted here (the
performance targets live in the benchmark)."""

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "batch.py"


def test_bench_batch__quick_run_writes_the_documented_keys(tmp_path):
    out = tmp_path / "batch.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--model", "small", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    d = json.loads(out.read_text())
    for key in (
        "benchmark",
        "machine",
        "model",
        "quick",
        "repeat",
        "first_process_call_s",
        "memory",
        "workload",
        "single_passage_s",
        "per_core",
        "thread_scaling",
        "vector_env",
        "targets",
        "peak_rss_mb",
    ):
        assert key in d, key
    assert d["model"] == "small" and d["quick"] is True and d["workload"]["dt_s"] == 5e-4
    assert [r["B"] for r in d["per_core"]] == [1, 4]
    for r in d["per_core"]:
        assert {"passages_per_s_per_core", "sequential_passages_per_s_per_core", "ratio"} <= set(r)
    assert {"B", "wall_1_thread_s", "wall_2_threads_s", "scaling"} <= set(d["thread_scaling"][0])
    assert {"peak_rss_growth_per_lane_mb", "lane_state_bytes"} <= set(d["memory"])
    v = d["vector_env"]
    assert "skipped" in v or (
        {"subproc_vec_env", "subproc_vec_env_again", "native"} <= set(v)
        and "ratio_vs_subproc" in v["native"][0]
    )
    if "native" in v:
        assert [r["num_envs"] for r in v["native"]] == [2]
    for t in d["targets"]:
        assert {"name", "value", "min", "pass"} <= set(t)
        assert ("PASS: " if t["pass"] else "FAIL: ") + t["name"] in proc.stderr


def test_bench_lanes_ceiling__small_run_is_self_consistent(tmp_path):
    """bench/lanes_ceiling.py runs; its decomposition adds up (S + 3P = T_3, S + L P = T_L, s + P = T_1)."""
    out = tmp_path / "ceiling.json"
    bench = BENCH.with_name("lanes_ceiling.py")
    cmd = [
        sys.executable,
        str(bench),
        "--model",
        "small",
        "--calls",
        "20",
        "--passages",
        "1",
        "--repeat",
        "1",
    ]
    proc = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    d = json.loads(out.read_text())
    sp = d["structure_part"]
    assert sp["lanes"] >= 2 and [r["blocks"] for r in sp["rows"]] == sorted(
        {min(100, sp["blocks_model"]), sp["blocks_model"]}
    )
    for r in sp["rows"]:
        assert r["single_step_us"] > 0 and r["lanes_step_us"] > 0
        assert abs(r["gain"] * r["lanes_over_single"] - sp["lanes"]) < 1e-9 * sp["lanes"]
    (row,) = d["decomposition"]["rows"]
    n = sp["lanes"]
    assert abs(row["S_s"] + 3 * row["P_s"] - row["T_3_s"]) < 1e-12
    assert abs(row["S_s"] + n * row["P_s"] - row[f"T_{n}_s"]) < 1e-12
    assert abs(row["s_s"] + row["P_s"] - row["T_1_s"]) < 1e-12
    assert abs(row["ratio_per_core"] - n * row["T_1_s"] / row[f"T_{n}_s"]) < 1e-12
