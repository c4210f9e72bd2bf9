"""Packaging: physics without gymnasium at run time, one version source, the wheel's contents, extras."""

import email
import importlib.metadata
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

import tbi_env

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())

# Imported first in the child (via sitecustomize): any import of the named top-level packages raises
# ImportError, as in an environment where they are not installed.
_BLOCKER = """
import sys

class _Blocker:
    blocked = {blocked!r}

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in self.blocked:
            raise ImportError(f"No module named {{name!r}} (blocked by the test)", name=name)
        return None

sys.meta_path.insert(0, _Blocker())
"""


def _run_without(tmp_path: Path, blocked: set[str], code: str) -> subprocess.CompletedProcess:
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_BLOCKER.format(blocked=sorted(blocked)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_physics__runs_without_gymnasium_installed(tmp_path):
    code = """
        import sys

        try:
            import gymnasium  # noqa: F401
        except ImportError:
            pass
        else:
            raise SystemExit("the blocker did not block gymnasium")

        import tbi_env
        from tbi_env.physics.api import load_model, simulate

        assert tbi_env.simulate is simulate
        res = simulate(model=load_model("small"), speed_kmh=200.0, band=(0.1, 30.0), seed=1)
        s = res.summary()
        assert s["contact_force_max"] > s["contact_force_min"] > 0.0, s
        for name in ("gymnasium", "stable_baselines3", "torch", "tbi_env.envs", "agents"):
            assert name not in sys.modules, name
        print("ok", s["bridge_displacement_max"])
    """
    proc = _run_without(tmp_path, {"gymnasium"}, code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok ")
    # the same passage with gymnasium importable gives the same number (registration changes nothing)
    res = tbi_env.simulate(speed_kmh=200.0, model="small", band=(0.1, 30.0), seed=1)
    assert float(proc.stdout.split()[1]) == res.summary()["bridge_displacement_max"]


def test_environment__import_without_gymnasium_names_the_missing_package(tmp_path):
    proc = _run_without(tmp_path, {"gymnasium"}, "import tbi_env.envs")
    assert proc.returncode != 0
    assert "gymnasium" in proc.stderr


def test_core__imports_without_matplotlib(tmp_path):
    """matplotlib is the ``plot`` extra: the simulator and the environment run without it."""
    code = """
        import sys

        import gymnasium as gym

        import tbi_env

        env = gym.make("tbi_env/TrackMaintenance-v0", model="small")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        assert "matplotlib" not in sys.modules
        print("ok")
    """
    proc = _run_without(tmp_path, {"matplotlib"}, code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_plot_features__without_matplotlib_name_the_plot_extra(tmp_path):
    """Every library entry point that plots refuses, without matplotlib, with the extra to install."""
    code = """
        import gymnasium as gym
        import pytest

        from tbi_env.paper._common import new_figure

        hint = "pip install 'tbi-env[plot]'"
        with pytest.raises(ImportError, match="render_mode='rgb_array' needs matplotlib"):
            gym.make("tbi_env/TrackMaintenance-v0", model="small", render_mode="rgb_array")
        with pytest.raises(ImportError) as e:
            import tbi_env.plotting  # noqa: F401
        assert str(e.value) == "tbi_env.plotting needs matplotlib, which is not installed: " + hint
        with pytest.raises(ImportError, match="the tbi paper figures needs matplotlib"):
            new_figure()
        print("ok")
    """
    proc = _run_without(tmp_path, {"matplotlib"}, code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_version__single_source():
    assert "version" not in PYPROJECT["project"]
    assert "version" in PYPROJECT["project"]["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "tbi_env.__version__"}
    assert importlib.metadata.version("tbi-env") == tbi_env.__version__


def test_dependencies__matplotlib_is_the_plot_extra():
    deps = PYPROJECT["project"]["dependencies"]
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert not any(d.startswith("matplotlib") for d in deps)
    assert any(d.startswith("matplotlib") for d in extras["plot"])
    # the test suite draws figures: the dev extra pulls the plot extra
    assert any(d.startswith("tbi-env[") and "plot" in d[8:].split("]")[0].split(",") for d in extras["dev"])


@pytest.mark.parametrize("package", sorted(PYPROJECT["tool"]["setuptools"]["package-data"]))
def test_package_data__every_pattern_matches_a_file(package):
    base = ROOT / package.replace(".", "/")
    for pattern in PYPROJECT["tool"]["setuptools"]["package-data"][package]:
        assert any(p.is_file() for p in base.glob(pattern)), f"{package}: {pattern!r} matches no file"


def test_wheel__contents_and_metadata(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for top in {
        p.split(".")[0].rstrip("*") for p in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    }:
        shutil.copytree(ROOT / top, src / top, ignore=ignore)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(src),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        (meta_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = email.message_from_string(zf.read(meta_name).decode())
    assert "tbi_env/py.typed" in names
    for preset in (ROOT / "tbi_env" / "presets").glob("*.toml"):
        assert f"tbi_env/presets/{preset.name}" in names
    # the committed reference sets and every shipped fit (agents/results/fitted and its subfolders)
    shipped = [
        p for p in (ROOT / "agents" / "results").rglob("*") if p.is_file() and "__pycache__" not in str(p)
    ]
    assert any(p.parent.name == "fitted" for p in shipped)
    for p in shipped:
        assert p.relative_to(ROOT).as_posix() in names, p
    assert not any("__pycache__" in n or n.endswith((".nbi", ".nbc")) for n in names)
    assert meta["Version"] == tbi_env.__version__
    requires = meta.get_all("Requires-Dist")
    assert not [r for r in requires if r.startswith("matplotlib") and "extra" not in r]
    assert any(r.startswith("matplotlib") and 'extra == "plot"' in r for r in requires)


def test_cli_simulate__runs_without_gymnasium_installed(tmp_path):
    code = """
        import sys

        from tbi_env.cli import main

        rc = main(["simulate", "--model", "small", "--speed", "200"])
        assert "gymnasium" not in sys.modules
        raise SystemExit(rc)
    """
    proc = _run_without(tmp_path, {"gymnasium"}, code)
    assert proc.returncode == 0, proc.stderr
    assert "km/h" in proc.stdout
