"""Shared fixtures of the environment tests: the small model (tests only) and an allow-list of warnings."""

from __future__ import annotations

import pytest

import tbi_env  # noqa: F401  (registers the env id)

ENV_ID = "tbi_env/TrackMaintenance-v0"
SMALL = {"model": "small"}


@pytest.fixture
def make_small():
    """Factory of unwrapped small-model envs; closes them after the test."""
    from tbi_env.envs import TrackMaintenanceEnv

    made = []

    def _make(**kwargs):
        env = TrackMaintenanceEnv(**{**SMALL, **kwargs})
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()
