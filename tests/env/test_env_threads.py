"""The scoped thread limit around a solve restores the process's settings afterwards."""

from __future__ import annotations

import numba
import pytest

from tbi_env.envs._threads import limited_threads


def test_limited_threads__scoped_and_restored():
    before = numba.get_num_threads()
    with limited_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with limited_threads(None):
        assert numba.get_num_threads() == before


def test_limited_threads__blas_pools_limited_when_threadpoolctl_is_installed():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with limited_threads(1):
        info = threadpoolctl.threadpool_info()
        assert all(p["num_threads"] == 1 for p in info if p.get("user_api") in ("blas", "openmp"))
