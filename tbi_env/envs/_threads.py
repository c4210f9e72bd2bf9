"""Scoped limit of BLAS/OpenMP and numba threads around a solver call (one thread per env worker).

Uses ``threadpoolctl`` when it is installed (it limits the already-loaded OpenBLAS/MKL/OpenMP pools of the
process for the duration of the ``with`` block and restores them after); otherwise only numba's thread
count is limited. Nothing is changed outside the block, so an env created in a user's main process does
not change that process's threading once the step returns. For subprocess workers (SB3 ``SubprocVecEnv``,
``gymnasium.make_vec(..., vectorization_mode="async")``) set ``OMP_NUM_THREADS=1`` etc. in the parent
before creating them as well; the workers inherit it.
"""

from __future__ import annotations

import contextlib
import sys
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
        numba = sys.modules.get("numba")
        prev = None
        if numba is not None:
            try:
                prev = numba.get_num_threads()
                numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
            except Exception:  # threading layer unavailable: nothing to limit
                prev = None
        try:
            yield
        finally:
            if prev is not None:
                numba.set_num_threads(prev)
