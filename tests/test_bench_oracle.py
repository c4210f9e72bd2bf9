"""bench/oracle.py runs (small two-band v1 model, two scenarios) and writes its JSON; no timing is asserted
here (the performance target lives in the benchmark)."""

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "oracle.py"
SMALL_V1 = {
    "version": 1,
    "model": "small",
    "bands": [[0.5, 5.0], [5.0, 30.0]],
    "sample_dx_m": 0.1,
    "dt": 1e-3,
}


def test_bench_oracle__small_run_writes_the_solves_and_times(tmp_path):
    out = tmp_path / "oracle.json"
    proc = subprocess.run(
        [
            sys.executable,
            str(BENCH),
            "--env-kwargs",
            json.dumps(SMALL_V1),
            "--scenarios",
            "8-9",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    d = json.loads(out.read_text())
    assert d["scenarios"] == [8, 9] and len(d["rows"]) == 2
    # train scenario 8 has both bands at their quality floor, 9 one (tests/agents/test_oracle_v1.py)
    assert [r["solves_all"] for r in d["rows"]] == [6, 6]
    assert [r["solves_skip"] for r in d["rows"]] == [2, 4]
    assert d["solves_per_scenario_skip"] == 3.0
    for key in ("linear_ratio", "linear_s_per_scenario_all", "full_feedback_s_per_scenario"):
        assert d[key] > 0, key
    assert ("PASS" in proc.stderr) or ("FAIL" in proc.stderr)
