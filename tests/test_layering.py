"""The physics subpackage stays free of RL: it never imports gymnasium, SB3 or torch."""

import ast
from pathlib import Path

import pytest

PHYSICS = Path(__file__).resolve().parents[1] / "tbi_env" / "physics"
FORBIDDEN = {"gymnasium", "gym", "stable_baselines3", "torch", "tbi_env.envs", "agents"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", sorted(PHYSICS.rglob("*.py")), ids=lambda p: p.name)
def test_physics_module__imports_no_rl(path):
    bad = {n for n in _imports(path) for f in FORBIDDEN if n == f or n.startswith(f + ".")}
    assert not bad, f"{path.name} imports {sorted(bad)}"
