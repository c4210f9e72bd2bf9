"""Scoped limit of BLAS/OpenMP and numba threads around a solver call (one thread per env worker).

Uses ``threadpoolctl`` when it is installed (it limits the already-loaded OpenBLAS/MKL/OpenMP pools of the
process for the duration of the ``with`` block and restores them after). numba is deliberately left
alone: the solver kernels are serial (no ``parallel=True``), and querying or setting numba's thread count
would launch its thread pool, after which numba refuses any change of ``NUMBA_NUM_THREADS`` in the
environment (it re-reads it at every compilation). Nothing is changed outside the block, so an env created in a user's main process does
not change that process's threading once the step returns. For subprocess workers (SB3 ``SubprocVecEnv``,
``gymnasium.make_vec(..., vectorization_mode="async")``) set ``OMP_NUM_THREADS=1`` etc. in the parent
before creating them as well; the workers inherit it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def limited_threads(n: int | None) -> Iterator[None]:
    """Limit native thread pools to ``n`` threads inside the block (``None``: no limit)."""
    if n is None:
        yield
        return
    with contextlib.ExitStack() as stack:
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # optional dependency
            pass
        else:
            stack.enter_context(threadpool_limits(limits=int(n)))
        yield
