"""Many passages in one call: :func:`simulate_batch`.

Passages that share a model and a time step share the assembled, factorised structure; the batched
backend (:mod:`tbi_env.physics.batched`) integrates them together. This module validates and prepares
every passage first (a bad argument is an error before any passage runs), groups the passages by
(model, dt), runs each group through the backend and returns one result, or one failure, per passage
in input order.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.results import PassageResult


def simulate_batch(
    passages: Sequence[Mapping[str, Any]],
    *,
    n_threads: int | None = None,
    errors: str = "return",
    method: str = "batched",
    grouping: str = "auto",
    **common: Any,
) -> list[PassageResult | DivergenceError]:
    """Simulate many passages; each entry of ``passages`` holds keyword arguments of
    :func:`tbi_env.simulate` (merged over ``common``).

    Parameters
    ----------
    passages : sequence of dict
        One dict of :func:`tbi_env.simulate` keyword arguments per passage (``speed_kmh`` [km/h],
        ``irregularity`` or ``band`` [m] with ``seed``/``rng``, ``contact_loss``, ``model``, ``dt``
        [s], ...); ``method`` is given once, for all.
    n_threads : int, optional
        Threads the batch is spread over (None: the CPUs of this process). The results do not depend
        on it, bit for bit.
    errors : {"return", "raise"}, default "return"
        "return": a passage whose integration diverges gives its :class:`DivergenceError` in its
        place, the others are unaffected; "raise": after all passages ran, the first failure in input
        order is raised.
    method : str, default "batched"
        "batched" (:mod:`tbi_env.physics.batched`), or any other registered backend
        (:func:`tbi_env.physics.backends.backend_names`), which then runs the passages one by one.
    grouping : {"auto", "lanes", "single"}, default "auto"
        For ``method="batched"``: which passages run together on the lane kernel and which one by one
        on the single-passage kernel (:data:`tbi_env.physics.batched.GROUPINGS`; "auto": lane groups
        only where every thread gets a full one). The results do not depend on it, bit for bit.
    **common : Any
        Keyword arguments of :func:`tbi_env.simulate` shared by all passages.

    Returns
    -------
    list of PassageResult or DivergenceError
        One per passage, in input order. Each PassageResult is the one :func:`tbi_env.simulate` gives
        for the same arguments, bit for bit.

    Raises
    ------
    ValueError
        For an invalid argument of any passage (before any passage runs; the message names the
        passage's index); :class:`~tbi_env.physics.limits.MemoryLimitError` (a ValueError) as soon as
        the passages prepared so far (their inputs and results are all held) and their models would
        exceed the memory limit (``memory_limit_bytes=`` among ``common``, see
        :func:`tbi_env.simulate`), before any passage runs.
    TypeError
        For an argument of the wrong type in any passage (before any passage runs).

    Examples
    --------
    >>> import numpy as np, tbi_env
    >>> kw = dict(model="small", dt=1e-3)
    >>> runs = tbi_env.simulate_batch([{"speed_kmh": v} for v in (200.0, 300.0)], **kw)
    >>> one = tbi_env.simulate(speed_kmh=300.0, **kw)
    >>> bool(np.array_equal(runs[1].contact_force, one.contact_force))
    True
    """
    from tbi_env.physics import batched, solver
    from tbi_env.physics.api import finish_passage, prepare_passage
    from tbi_env.physics.backends import backend_for_method
    from tbi_env.physics.batched import LaneInput, check_grouping, check_threads

    if errors not in ("return", "raise"):
        raise ValueError(f"errors = {errors!r} is invalid; valid: 'return', 'raise'")
    backend = backend_for_method(method)
    n_threads = check_threads(n_threads)
    grouping = check_grouping(grouping)
    keys = _passage_keys()
    if isinstance(passages, Mapping | str | bytes) or not isinstance(passages, Sequence):
        raise TypeError(
            f"passages must be a sequence of dicts of simulate() arguments, got {type(passages).__name__}"
        )
    bad = sorted(set(common) - set(keys))
    if bad:
        raise TypeError(f"simulate_batch got unknown keyword argument(s) {bad}; valid: {list(keys)}")
    from tbi_env.physics import limits
    from tbi_env.physics.api import passage_memory
    from tbi_env.physics.solver import model_memory

    lim = limits.resolve_limit(common.get("memory_limit_bytes"))
    held: dict[str, int] = {}  # estimated bytes of the passages prepared so far, by part
    models: dict[Any, int] = {}  # estimated bytes of each distinct model
    inputs = []
    for i, p in enumerate(passages):
        if not isinstance(p, Mapping):
            raise TypeError(f"passages[{i}] must be a dict of simulate() arguments, got {type(p).__name__}")
        bad = sorted(set(p) - set(keys))
        if bad:
            raise TypeError(f"passages[{i}] has unknown simulate() argument(s) {bad}; valid: {list(keys)}")
        try:
            inp = prepare_passage(**{**common, **p}, stacklevel=3)
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"passages[{i}]: {exc}") from exc
        # every prepared passage and its results are held until the end: the batch as a whole must fit
        for k, v in passage_memory(inp.model, inp.n_steps, inp.record_every).items():
            held[k] = held.get(k, 0) + v
        if inp.model not in models:
            models[inp.model] = sum(model_memory(inp.model).values())
        limits.check_memory(
            f"simulate_batch ({i + 1} of {len(passages)} passages prepared)",
            {**held, "assembled models": sum(models.values())},
            limit=lim,
            advice="run the passages in smaller batches, with a larger dt or record_every",
        )
        inputs.append(inp)

    groups: dict[tuple, list[int]] = {}
    for i, inp in enumerate(inputs):
        groups.setdefault((inp.model, inp.dt, inp.record_every), []).append(i)
    out: list[PassageResult | DivergenceError | None] = [None] * len(inputs)
    for (model, dt, rec), idx in groups.items():
        asm = solver.assembled(model, dt)
        if hasattr(backend, "run_batch"):
            lanes = [
                LaneInput(
                    speed=inputs[i].speed,
                    x0w=inputs[i].x0w,
                    n_steps=inputs[i].n_steps,
                    r=inputs[i].r,
                    contact_loss=inputs[i].contact_loss,
                )
                for i in idx
            ]
            if asm.integrator != "newmark":
                # the lane kernel runs Newmark only: generalised-α passages run on the single-passage kernel
                raw = batched.run_batch(asm, lanes, record_every=rec, n_threads=n_threads, grouping="single")
            elif method == "batched":
                raw = backend.run_batch(asm, lanes, record_every=rec, n_threads=n_threads, grouping=grouping)
            else:  # a registered backend with its own run_batch (its own grouping, if any)
                raw = backend.run_batch(asm, lanes, record_every=rec, n_threads=n_threads)
        else:
            raw = []
            for i in idx:
                try:
                    raw.append(backend.run(asm, **inputs[i].backend_kwargs()))
                except DivergenceError as exc:
                    raw.append(exc)
        for i, r in zip(idx, raw, strict=True):
            out[i] = r if isinstance(r, DivergenceError) else finish_passage(inputs[i], r, asm)
    if errors == "raise":
        for res in out:
            if isinstance(res, DivergenceError):
                raise res
    return out  # type: ignore[return-value]


class PassagePool:
    """Passages solved one by one on worker threads while the caller prepares the next ones.

    :meth:`imap` runs each passage exactly as :func:`tbi_env.simulate` does (the single-passage kernel,
    which releases the GIL), on a pool of ``n_threads`` threads, and yields the results in input order.
    The passages are taken from the input iterable lazily, on the calling thread, so that the caller's
    own work (preparing the next passage, finishing the last one) overlaps with the solves. This is how
    :class:`tbi_env.envs.vector.TrackMaintenanceVectorEnv` steps a few sub-envs: with fewer passages than
    lane groups for every thread, a lane group would cost nearly as much as a full one
    (:data:`tbi_env.physics.batched.GROUPINGS`).

    Each result is bit for bit the one :func:`tbi_env.simulate` gives for the same arguments, whatever
    ``n_threads`` (each solve has its own state; nothing is shared but read-only model arrays).

    Parameters
    ----------
    n_threads : int, optional
        Worker threads (None: the CPUs of this process). The threads are started at the first use and
        kept until :meth:`close`.

    Examples
    --------
    >>> import numpy as np, tbi_env
    >>> from tbi_env.physics.batch import PassagePool
    >>> kw = [{"speed_kmh": v, "model": "small", "dt": 1e-3} for v in (200.0, 300.0)]
    >>> with PassagePool(2) as pool:
    ...     runs = list(pool.imap(kw))
    >>> bool(np.array_equal(runs[1].contact_force, tbi_env.simulate(**kw[1]).contact_force))
    True
    """

    def __init__(self, n_threads: int | None = None) -> None:
        from tbi_env.physics.batched import check_threads

        self.n_threads = check_threads(n_threads)
        self._ex: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()

    def __enter__(self) -> PassagePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker threads (after the solves in flight)."""
        if self._ex is not None:
            self._ex.shutdown(wait=True)
            self._ex = None

    @staticmethod
    def _solve(kwargs: Mapping[str, Any], catch: type[BaseException]) -> Any:
        from tbi_env.physics.api import simulate

        try:
            return simulate(**kwargs)
        except catch as exc:
            return exc

    def imap(
        self, passages: Iterable[Mapping[str, Any]], *, errors: str = "divergence"
    ) -> Iterator[PassageResult | Exception]:
        """Solve ``passages`` (dicts of :func:`tbi_env.simulate` arguments); yield one result per passage,
        in input order: its PassageResult, or the :class:`DivergenceError` that stopped it. Any other
        exception of a passage is raised when its result is reached (``errors="divergence"``) or given
        in its place (``errors="return"``: every ``Exception``).

        All passages are submitted before the first result is yielded; an exception raised while taking
        the next passage from ``passages`` waits for the passages already submitted, then propagates.
        """
        if errors not in ("divergence", "return"):
            raise ValueError(f"errors = {errors!r} is invalid; valid: 'divergence', 'return'")
        return self._imap(passages, DivergenceError if errors == "divergence" else Exception)

    def _imap(self, passages: Iterable[Mapping[str, Any]], catch: type[Exception]) -> Iterator[Any]:
        from tbi_env.physics.kernel import _slp_vectorize

        # the kernels read numba's SLP flag (process-global) when they compile: it is held on this
        # thread until every solve of this call has ended, whatever the workers' own toggles do
        with self._lock, _slp_vectorize():
            if self._ex is None:
                self._ex = ThreadPoolExecutor(max_workers=self.n_threads, thread_name_prefix="tbi-pool")
            futures: list[Future] = []
            try:
                for kw in passages:
                    if not isinstance(kw, Mapping):
                        raise TypeError(
                            f"passages[{len(futures)}] must be a dict of simulate() arguments, "
                            f"got {type(kw).__name__}"
                        )
                    futures.append(self._ex.submit(self._solve, dict(kw), catch))
            except BaseException:
                for f in futures:
                    f.cancel()
                for f in futures:
                    if not f.cancelled():
                        f.exception()  # wait: no solve may outlive the SLP hold
                raise
            try:
                for f in futures:
                    yield f.result()
            finally:  # a caller that stops early: the solves still in flight end before the hold does
                for f in futures:
                    if not f.cancel():
                        f.exception()


def _passage_keys() -> tuple[str, ...]:
    """The keyword arguments of one passage: those of :func:`~tbi_env.physics.api.prepare_passage`."""
    import inspect

    from tbi_env.physics.api import prepare_passage

    return tuple(k for k in inspect.signature(prepare_passage).parameters if k != "stacklevel")
