"""The batched backend: many passages of one (model, dt) in one call, spread over threads.

The passages of a batch share the assembled model (``Assembled``: the factorised structure, the
rail compliance, the vehicle matrices), which is built or fetched once; each passage is then
integrated by the compiled single-passage kernel (:func:`tbi_env.physics.kernel.passage_kernel`,
which releases the GIL) on one thread of a pool. Every passage's result is therefore the one
:func:`tbi_env.physics.solver.run_passage` gives, bit for bit, whatever the thread count, the batch
size or the position of the passage in the batch; a passage that diverges is reported in its place
(its :class:`~tbi_env.physics.errors.DivergenceError`) and the others are unaffected.

What this backend does not do (yet): integrate several passages in SIMD lanes of one thread. Why,
and what it would take, is in ``docs/solver.md`` ("Batched passages").
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.kernel import _slp_vectorize
from tbi_env.physics.results import KernelOutput
from tbi_env.physics.solver import Assembled, run_passage


@dataclass(frozen=True, kw_only=True, eq=False)
class LaneInput:
    """One passage of a batch, SI units (the arguments of
    :meth:`~tbi_env.physics.backends.PassageBackend.run`).

    Attributes
    ----------
    speed : train speed [m/s].
    x0w : (n_w,) wheelset positions at t = 0 [m].
    n_steps : number of time steps.
    r : (n_steps + 1, n_w) irregularity under each wheelset at each step [m] (positive up).
    contact_loss : allow wheel-rail separation.
    """

    speed: float
    x0w: np.ndarray
    n_steps: int
    r: np.ndarray
    contact_loss: bool


def default_threads() -> int:
    """Threads of a batch by default: the CPUs this process may run on (``os.sched_getaffinity``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check_threads(n_threads: object) -> int:
    """``n_threads`` as an int >= 1 (None: :func:`default_threads`); a ValueError otherwise."""
    if n_threads is None:
        return default_threads()
    if isinstance(n_threads, bool) or not isinstance(n_threads, int | np.integer) or int(n_threads) < 1:
        raise ValueError(f"n_threads = {n_threads!r} is invalid; expected an integer >= 1 or None")
    return int(n_threads)


def run_batch(
    asm: Assembled,
    lanes: Sequence[LaneInput],
    *,
    record_every: int = 1,
    window: bool = True,
    n_threads: int | None = None,
) -> list[KernelOutput | DivergenceError]:
    """Integrate the passages ``lanes`` of the assembled model ``asm``.

    Parameters
    ----------
    asm : the assembled model at its step ``asm.dt`` [s], shared by all passages.
    lanes : the passages.
    record_every : record every k-th step (k >= 1).
    window : as for :func:`~tbi_env.physics.solver.run_passage` (False: full sweeps, the exact
        reference of the integration window and the reach).
    n_threads : threads the passages are spread over (None: :func:`default_threads`; never more
        than passages). The results do not depend on it.

    Returns
    -------
    list, per passage in input order, of its :class:`KernelOutput` or of the
    :class:`DivergenceError` that stopped it.

    Examples
    --------
    >>> import numpy as np
    >>> from tbi_env.physics import solver
    >>> from tbi_env.physics.api import load_model, passage_geometry
    >>> m = load_model("small"); asm = solver.assembled(m, 1e-3)
    >>> lanes = []
    >>> for v in (60.0, 80.0):
    ...     x0w, n = passage_geometry(m, v, 1e-3)
    ...     lanes.append(LaneInput(speed=v, x0w=x0w, n_steps=n, r=np.zeros((n + 1, len(x0w))),
    ...                            contact_loss=True))
    >>> outs = run_batch(asm, lanes, n_threads=2)
    >>> one = solver.run_passage(asm, speed=80.0, x0w=lanes[1].x0w, n_steps=lanes[1].n_steps,
    ...                          r=lanes[1].r, contact_loss=True)
    >>> bool(np.array_equal(outs[1].contact_force, one.contact_force))  # bit for bit
    True
    """
    nt = check_threads(n_threads)
    if isinstance(record_every, bool) or not isinstance(record_every, int | np.integer) or record_every < 1:
        raise ValueError(f"record_every = {record_every!r} is invalid; expected an integer >= 1")
    lanes = list(lanes)
    for k, ln in enumerate(lanes):
        if not isinstance(ln, LaneInput):
            raise TypeError(f"lanes[{k}] must be a LaneInput, got {type(ln).__name__}")
    if not lanes:
        return []

    def one(ln: LaneInput) -> KernelOutput | DivergenceError:
        try:
            return run_passage(
                asm,
                speed=ln.speed,
                x0w=ln.x0w,
                n_steps=ln.n_steps,
                r=ln.r,
                contact_loss=ln.contact_loss,
                record_every=int(record_every),
                window=window,
            )
        except DivergenceError as exc:
            return exc

    # The first passage runs on the calling thread: it compiles the kernel (or loads it from numba's
    # cache) under the SLP flag of _slp_vectorize, which is process-global state that worker threads
    # must not toggle while another thread compiles.
    with _slp_vectorize():
        first = one(lanes[0])
    rest = lanes[1:]
    nt = min(nt, len(rest))
    if nt <= 1:
        return [first, *[one(ln) for ln in rest]]
    with ThreadPoolExecutor(max_workers=nt, thread_name_prefix="tbi-batch") as ex:
        return [first, *ex.map(one, rest)]


@dataclass(frozen=True)
class BatchedBackend:
    """The batched backend as a :class:`~tbi_env.physics.backends.PassageBackend` (``method="batched"``
    of :func:`tbi_env.simulate`: a batch of one) with :meth:`run_batch` for many passages."""

    name: str = "batched"

    def run(
        self,
        asm: Assembled,
        *,
        speed: float,
        x0w: np.ndarray,
        n_steps: int,
        r: np.ndarray,
        contact_loss: bool,
        record_every: int,
    ) -> KernelOutput:
        """See :meth:`~tbi_env.physics.backends.PassageBackend.run`."""
        (out,) = run_batch(
            asm,
            [LaneInput(speed=speed, x0w=x0w, n_steps=n_steps, r=r, contact_loss=contact_loss)],
            record_every=record_every,
            n_threads=1,
        )
        if isinstance(out, DivergenceError):
            raise out
        return out

    def run_batch(
        self,
        asm: Assembled,
        lanes: Sequence[LaneInput],
        *,
        record_every: int,
        n_threads: int | None = None,
    ) -> list[KernelOutput | DivergenceError]:
        """See :func:`run_batch`."""
        return run_batch(asm, lanes, record_every=record_every, n_threads=n_threads)
