"""The execution seam on a local Ray cluster (``ray.init(num_cpus=2)``, started once for the module): the
same results as the local run, bit for bit, for generic tasks, the episodes of the benchmark, the oracle,
the grid search and the paper sweep; a killed worker's task retried; the ``--ray`` options."""

import json
import os
import signal
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from tbi_env import executor as X  # noqa: E402

pytestmark = pytest.mark.slow

SMALL = {"model": "small"}


@pytest.fixture(scope="module")
def ray_cluster():
    if ray.is_initialized():
        ray.shutdown()
    # address="local": a new local cluster even when `ray start` runs one on this machine
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    # this module's task functions travel by value (the workers need not import the test module)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ex = X.RayExecutor()  # uses the connection above (left open by close())
    yield ex
    ex.close()
    ray.shutdown()


def square(payload):
    return {"x": payload, "y": payload * payload, "f": payload / 7.0, "pid": None}


def die_once(payload):
    """Kills its own Ray worker process on the first attempt of task 3 (marker file)."""
    x, marker = payload
    m = Path(marker)
    if x == 3 and not m.exists():
        m.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return square(x)


def fail(payload):
    if payload == 1:
        raise ValueError(f"task {payload} refuses")
    return payload


def test_ray_gives_the_local_results(ray_cluster):
    tasks = {f"t{i}": i for i in range(9)}
    seen = []
    out = dict(ray_cluster.map(square, tasks, progress=lambda tid, r: seen.append(tid)))
    assert sorted(seen) == sorted(tasks)
    with X.LocalExecutor(1) as local:
        assert out == dict(local.map(square, tasks))
    d = ray_cluster.describe()
    assert d["kind"] == "ray" and d["n_workers"] == 2 and d["n_nodes"] == 1


def test_a_killed_ray_worker_is_retried(ray_cluster, tmp_path):
    marker = tmp_path / "killed"
    tasks = {f"t{i}": (i, str(marker)) for i in range(6)}
    out = X.run_tasks(ray_cluster, die_once, tasks)
    assert marker.is_file()  # task 3 did kill its worker process
    assert out == {f"t{i}": square(i) for i in range(6)}


def test_a_task_exception_propagates_with_its_type(ray_cluster):
    with pytest.raises(ValueError, match="task 1 refuses"):
        X.run_tasks(ray_cluster, fail, {f"t{i}": i for i in range(3)})


def test_make_executor_addresses(ray_cluster):
    ex = X.make_executor("local", 2)  # Ray already initialised here: that connection is used
    assert isinstance(ex, X.RayExecutor) and ex.describe()["address"] == "local"
    ex.close()
    assert ray.is_initialized()  # not ours to shut down
    assert isinstance(X.make_executor(None, 2), X.LocalExecutor)


def test_episodes_on_ray_equal_the_local_ones(ray_cluster):
    from agents import baselines as B
    from agents.evaluation import evaluate_policies, make_eval_env

    env = make_eval_env(SMALL)
    try:
        pols = B.baselines_from_env(env, ["do-nothing", "random", "threshold"])
    finally:
        env.close()
    ks = [0, 1, 2, 5]
    local = evaluate_policies(pols, ks, env_kwargs=SMALL, n_workers=1)
    on_ray = evaluate_policies(pols, ks, env_kwargs=SMALL, executor=ray_cluster, chunk=1)
    assert on_ray == local  # every field, bit for bit (dataclass equality of floats)
    assert [(r.policy, r.scenario) for r in on_ray] == [(p, k) for p in pols for k in ks]


def test_oracle_on_ray_equals_local_and_its_results_come_back(ray_cluster, tmp_path):
    from agents.evaluation import evaluate_policies
    from agents.oracle import OraclePolicy

    local = evaluate_policies(
        {"oracle": OraclePolicy(cache_dir=tmp_path / "a")}, [0], env_kwargs=SMALL, n_workers=1
    )
    pol = OraclePolicy(cache_dir=tmp_path / "b")
    on_ray = evaluate_policies({"oracle": pol}, [0], env_kwargs=SMALL, executor=ray_cluster)
    assert on_ray == local
    a = OraclePolicy.cached_results(tmp_path / "a", "test", [0])
    b = OraclePolicy.cached_results(tmp_path / "b", "test", [0])  # written here from the worker's result
    assert set(a) == set(b) == {0}
    drop = {"wall_time_s"}
    assert {k: v for k, v in a[0].items() if k not in drop} == {
        k: v for k, v in b[0].items() if k not in drop
    }


def test_grid_search_on_ray_equals_local(ray_cluster):
    from agents import baselines as B
    from agents import grid_search as G
    from agents.evaluation import make_eval_env

    env = make_eval_env(SMALL)
    try:
        d = B.env_policy_defaults(env)
    finally:
        env.close()
    args = (d["layout"], d["limits_mm"], d["methods"])
    local = G.search_threshold_policy(*args, env_kwargs=SMALL, scenarios=range(3), n_workers=1)
    on_ray = G.search_threshold_policy(*args, env_kwargs=SMALL, scenarios=range(3), executor=ray_cluster)
    assert on_ray.table == local.table and on_ray.best_params == local.best_params
    assert on_ray.n_evaluations == local.n_evaluations


def test_paper_sweep_on_ray_equals_local(ray_cluster, tmp_path):
    from tbi_env.paper import sweep
    from tbi_env.paper._common import RunOptions

    opts = RunOptions(model="small", show_progress=False, dt=0.002)
    speeds, bands = (250.0, 320.0), ((0.1, 30.0), None)
    local = sweep.run_sweep_grid(speeds, bands, opts)
    on_ray = sweep.run_sweep_grid(speeds, bands, opts, executor=ray_cluster)
    assert list(on_ray) == list(local)
    for k in local:
        assert {n: repr(v) for n, v in on_ray[k].items()} == {n: repr(v) for n, v in local[k].items()}


def test_benchmark_cli_with_ray_writes_the_local_records(ray_cluster, tmp_path):
    from agents import benchmark as B

    common = [
        "--policies",
        "do-nothing,threshold",
        "--n-scenarios",
        "3",
        "--env-kwargs",
        json.dumps(SMALL),
        "--no-reference",
        "--no-cache",
        "--no-plot",
        "--no-progress",
        "--n-workers",
        "1",
    ]
    assert B.main([*common, "--out", str(tmp_path / "local")]) == 0
    assert B.main([*common, "--out", str(tmp_path / "ray"), "--ray"]) == 0
    a = (tmp_path / "local" / "episodes.csv").read_text()
    b = (tmp_path / "ray" / "episodes.csv").read_text()
    assert a == b
    meta = json.loads((tmp_path / "ray" / "summary.json").read_text())["meta"]
    assert meta["executor"]["kind"] == "ray"
    assert not (tmp_path / "ray" / B.JOURNAL_NAME).exists()  # removed once the results are written


def test_paper_sweep_cli_with_ray(ray_cluster, tmp_path):
    pytest.importorskip("matplotlib")
    from tbi_env.cli import main

    base = ["paper", "sweep", "--model", "small", "--speeds", "250,300", "--dt", "0.002", "--no-progress"]
    assert main([*base, "--out", str(tmp_path / "local")]) == 0
    assert main([*base, "--out", str(tmp_path / "ray"), "--ray"]) == 0
    assert (tmp_path / "local" / "sweep.md").read_text() == (tmp_path / "ray" / "sweep.md").read_text()


def test_grid_search_cli_with_ray(ray_cluster, tmp_path):
    from agents import grid_search as G

    base = ["--env-kwargs", json.dumps(SMALL), "--grid-scenarios", "2", "--no-progress"]
    assert G.main([*base, "--n-workers", "1", "--out", str(tmp_path / "local.json")]) == 0
    assert G.main([*base, "--ray", "--out", str(tmp_path / "ray.json")]) == 0
    a = G.load_result(tmp_path / "local.json")
    b = G.load_result(tmp_path / "ray.json")
    assert a.table == b.table and a.best_params == b.best_params


def test_reference_cli_with_ray(ray_cluster, tmp_path):
    from agents import reference as R

    base = ["--scenarios", "0-2", "--oracle-scenarios", "0", "--policies", "do-nothing,oracle"]
    base += ["--env-kwargs", json.dumps(SMALL), "--n-workers", "1"]
    assert R.main([*base, "--dir", str(tmp_path / "a"), "--cache-dir", str(tmp_path / "ca")]) == 0
    assert R.main([*base, "--dir", str(tmp_path / "b"), "--cache-dir", str(tmp_path / "cb"), "--ray"]) == 0
    (a,) = (tmp_path / "a").glob("*.csv.gz")
    (b,) = (tmp_path / "b").glob("*.csv.gz")
    assert a.read_bytes() == b.read_bytes()
    ma = json.loads(a.with_name(a.name.replace(".csv.gz", ".json")).read_text())
    mb = json.loads(b.with_name(b.name.replace(".csv.gz", ".json")).read_text())
    assert mb["generated"]["executor"]["kind"] == "ray"
    assert set(ma["oracle_results"]) == set(mb["oracle_results"]) == {"0"}
    assert ma["oracle_results"]["0"]["action"] == mb["oracle_results"]["0"]["action"]


def test_full_feedback_cli_with_ray_writes_the_local_dataset(ray_cluster, tmp_path):
    from agents import full_feedback as F

    kw = {"model": "small", "bands": [[0.5, 5.0], [5.0, 30.0]], "sample_dx_m": 0.1, "dt": 1e-3}
    base = ["--scenarios", "0-1", "--env-kwargs", json.dumps(kw), "--n-workers", "1", "--no-progress"]
    assert F.main([*base, "--out", str(tmp_path / "a.npz")]) == 0
    assert F.main([*base, "--out", str(tmp_path / "b.npz"), "--ray"]) == 0
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    ma = json.loads((tmp_path / "a.json").read_text())
    mb = json.loads((tmp_path / "b.json").read_text())
    assert ma["runs"][-1]["executor"]["kind"] == "local"
    assert mb["runs"][-1]["executor"]["kind"] == "ray"
