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
from numba import njit

from tbi_env.physics._generated_lanes import (
    LANES,
    rhs_forward_lanes,
    sweep_backward_lanes,
    sweep_backward_update_lanes,
    sweep_forward_lanes,
)
from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.kernel import (
    _slp_vectorize,
    advance_wheels,
    contact_forces,
    contact_gap,
    contact_matrix,
    contact_span,
    diverged,
    enter_window,
    prescribed_loads,
    record,
    solve_contact,
    train_free,
    train_update,
)
from tbi_env.physics.results import KernelOutput
from tbi_env.physics.solver import (
    LIMIT_U,
    Assembled,
    divergence_error,
    divergence_force_limit,
    factor_track,
    initial_state,
)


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


@njit(cache=True, nogil=True)
def lanes_kernel(
    factor, track, NZ, nzs, VmT, VcT, AvT, Hc, c_veh, c_dof, body_local, cidx, pres, kH,
    x0w, dt, rec_every, win_margin, limit_u, limit_F,
    speed, n_steps, contact_loss, rr, qv, uws,
    u, v, a, uv, vv, av, Fall, active,
    o_bd, o_ba, o_ra, o_rel, o_cb, o_F, o_sep, status, fail_step,
):  # pragma: no cover - numba
    """Integrate LANES passages of one assembled model; each lane as :func:`~tbi_env.physics.kernel.passage_kernel`.

    Structure vectors lane-innermost, ``u[row * LANES + lane]`` (ghost-padded block layout); everything
    else lane-outer: train state uv, vv, av, qv (LANES, n_veh, nd), uws (LANES, n_c), Fall (LANES, n_w),
    active (LANES, n_c), rr (n_max + 1, LANES, n_w), outputs (LANES, n_rec_max, ·). Per lane: speed
    [m/s], n_steps (-1: an idle lane), contact_loss. ``status[lane]`` (out): 0 done, 1 diverged,
    2 contact problem failed, at ``fail_step[lane]``. ``NZ[nzs[t]:nzs[t+1]]``: nonzero (column, row, M, C)
    entries of block-row type t.
    """
    FD, FW, narrow, segs, coef, reach = factor.FD, factor.FW, factor.narrow, factor.segs, factor.coef, factor.reach
    rail_pos, x_nodes, node_block, Ginv = track.rail_pos, track.x_nodes, track.node_block, track.Ginv
    mid_b, mid_r, bridge_end = track.mid_b, track.mid_r, track.bridge_end
    ns = u.shape[0]
    nveh = uv.shape[1]
    nd = uv.shape[2]
    nw = x0w.shape[0]
    nc = c_veh.shape[0]
    nn = x_nodes.shape[0]
    nb = FD.shape[0]
    w1 = np.zeros(ns)
    w2 = np.zeros(ns)
    bs = np.zeros(ns)
    un = np.zeros(ns)
    u0 = np.zeros(ns)
    fx = np.zeros(ns)
    w1v = np.empty(nd)
    w2v = np.empty(nd)
    v0 = np.zeros((LANES, nveh, nd))
    g0 = np.empty((LANES, nc))
    Fc = np.zeros((LANES, nc))
    W = np.empty((LANES, nc, nc))
    Gb = np.zeros((LANES, nc, nc, 4, 4))
    near = np.zeros((LANES, nc, nc), dtype=np.bool_)
    idx_w = np.empty(nc, dtype=np.int64)
    L_w = np.empty((nc, nc))
    y_w = np.empty(nc)
    r_w = np.empty(nc)
    d_w = np.empty(nc)
    ew = np.zeros((LANES, nw), dtype=np.int64)
    eprev = np.full((LANES, nw), -2, dtype=np.int64)
    Nw = np.zeros((LANES, nw, 4))
    onr = np.zeros((LANES, nw), dtype=np.bool_)
    chg = np.zeros((LANES, nw), dtype=np.bool_)
    wheel_of_c = np.empty(nc, dtype=np.int64)
    has_fx = False
    for j in range(nw):
        if cidx[j] >= 0:
            wheel_of_c[cidx[j]] = j
        else:
            has_fx = True
    xmax0 = x0w[0]
    for j in range(nw):
        xmax0 = max(xmax0, x0w[j])
    for j in range(nw):
        e = 0
        while e < nn - 2 and x0w[j] > x_nodes[e + 1]:
            e += 1
        for ln in range(LANES):
            ew[ln, j] = e
    nhi = np.zeros(LANES, dtype=np.int64)
    bhi = np.full(LANES, nb - 1, dtype=np.int64)
    wv_hi = np.full(LANES, -1, dtype=np.int64)
    rear = np.zeros(LANES, dtype=np.int64)
    hb = np.zeros(LANES, dtype=np.int64)
    hf = np.zeros(LANES, dtype=np.int64)
    mh = np.zeros(LANES, dtype=np.int64)  # upper block of each lane's full sweeps (-1: not integrating)
    run = np.zeros(LANES, dtype=np.bool_)
    n_max = 0
    for ln in range(LANES):
        status[ln] = 0
        fail_step[ln] = -1
        n_max = max(n_max, n_steps[ln])
    rec = 0
    for step in range(0, n_max + 1):
        t = step * dt
        n_run = 0
        for ln in range(LANES):
            run[ln] = status[ln] == 0 and step <= n_steps[ln]
            if run[ln]:
                n_run += 1
                if win_margin >= 0.0:
                    xb = max(xmax0 + speed[ln] * t, bridge_end) + win_margin
                    while nhi[ln] < nn - 1 and x_nodes[nhi[ln]] < xb:
                        nhi[ln] += 1
                    bhi[ln] = node_block[nhi[ln]]
                advance_wheels(x0w, speed[ln], t, x_nodes, ew[ln], Nw[ln], onr[ln], chg[ln], eprev[ln], step)
        if n_run == 0:
            break
        if step > 0:
            # ---- 1. effective loads + forward sweep (all lanes) ----
            hi_all = -1
            for ln in range(LANES):
                mh[ln] = bhi[ln] if run[ln] else -1
                hi_all = max(hi_all, mh[ln])
                if run[ln]:
                    wtop = min(bhi[ln] + 1, nb - 1)
                    if wv_hi[ln] < wtop:
                        enter_window(u, v, a, w1, w2, coef, wv_hi[ln] + 1, wtop, LANES, ln)
                        wv_hi[ln] = wtop
                    if has_fx:
                        prescribed_loads(fx, rail_pos, ew[ln], Nw[ln], onr[ln], cidx, pres, False, LANES, ln)
            rhs_forward_lanes(NZ, nzs, segs, FW, narrow, w1, w2, fx, has_fx, bs, un, hi_all)
            lo_u = nb
            hi_u = -1
            for ln in range(LANES):
                if not run[ln]:
                    rear[ln] = nb
                    hb[ln] = -1
                    hf[ln] = -1
                    continue
                if has_fx:
                    prescribed_loads(fx, rail_pos, ew[ln], Nw[ln], onr[ln], cidx, pres, True, LANES, ln)
                train_free(VmT, VcT, qv[ln], uv[ln], vv[ln], av[ln], coef, w1v, w2v, v0[ln])
                r_, front = contact_span(cidx, onr[ln], ew[ln], node_block, bhi[ln])
                rear[ln] = r_
                hb[ln] = min(bhi[ln], front + reach[0])
                hf[ln] = min(bhi[ln], front + reach[1])
                if r_ <= bhi[ln]:
                    lo_u = min(lo_u, r_)
                    hi_u = max(hi_u, max(hb[ln], hf[ln]))
                else:
                    hb[ln] = -1
                    hf[ln] = -1
            # ---- 2. contact-free structure response where the contact problem reads it ----
            if lo_u <= hi_u:
                sweep_backward_lanes(FD, narrow, un, u0, lo_u, hi_u, rear, hb)
            # ---- 3. contact problem, lane by lane ----
            for ln in range(LANES):
                if not run[ln]:
                    continue
                contact_gap(rr[step, ln], v0[ln], c_veh, c_dof, uws[ln], wheel_of_c, onr[ln], ew[ln], Nw[ln],
                            u0, rail_pos, g0[ln], LANES, ln)
                contact_matrix(Hc, Ginv, wheel_of_c, ew[ln], onr[ln], chg[ln], Nw[ln], near[ln], Gb[ln], W[ln], kH)
                if nc > 0:
                    it = solve_contact(W[ln], g0[ln], active[ln], contact_loss[ln], Fc[ln], idx_w, L_w, y_w, r_w, d_w)
                    if it < 0:
                        status[ln] = 2
                        fail_step[ln] = step
                        run[ln] = False
                        rear[ln] = nb
                        hf[ln] = -1
                        mh[ln] = -1
                        continue
                contact_forces(cidx, pres, Fc[ln], Fall[ln], onr[ln], ew[ln], Nw[ln], bs, rail_pos, LANES, ln)
            # ---- 4. updates ----
            lo_u = nb
            hi_u = -1
            hi_all = -1
            for ln in range(LANES):
                hi_all = max(hi_all, mh[ln])
                if run[ln] and rear[ln] <= bhi[ln]:
                    lo_u = min(lo_u, rear[ln])
                    hi_u = max(hi_u, hf[ln])
            if lo_u <= hi_u:
                sweep_forward_lanes(FW, narrow, bs, un, lo_u, hi_u, rear, hf)
            if hi_all >= 0:
                sweep_backward_update_lanes(FD, narrow, un, u, v, a, w1, w2, coef, hi_all, mh)
            for ln in range(LANES):
                if not run[ln]:
                    continue
                train_update(AvT, c_veh, c_dof, Fc[ln], v0[ln], uv[ln], vv[ln], av[ln], coef)
                if diverged(Fall[ln], uv[ln], u, mid_b, limit_F, limit_u, step % 32 == 0, bhi[ln], LANES, ln):
                    status[ln] = 1
                    fail_step[ln] = step
                    run[ln] = False
        # ---- record ----
        if step % rec_every == 0:
            for ln in range(LANES):
                if run[ln]:
                    record(o_bd[ln], o_ba[ln], o_ra[ln], o_rel[ln], o_cb[ln], o_F[ln], o_sep[ln], rec, u, a, av[ln],
                           Fall[ln], uv[ln], uws[ln], rr[step, ln], mid_b, mid_r, body_local, cidx, c_veh, c_dof,
                           onr[ln], ew[ln], Nw[ln], rail_pos, LANES, ln)
            rec += 1
    return 0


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
        if not np.array_equal(np.asarray(ln.x0w, dtype=float), np.asarray(lanes[0].x0w, dtype=float)):
            raise ValueError(f"lanes[{k}].x0w differs from lanes[0].x0w: the passages of a batch share the model")
    if not lanes:
        return []
    groups = [lanes[i : i + LANES] for i in range(0, len(lanes), LANES)]

    def one(g: list[LaneInput]) -> list[KernelOutput | DivergenceError]:
        return _run_group(asm, g, int(record_every), window)

    # The first group runs on the calling thread: it compiles the kernel (or loads it from numba's
    # cache) under the SLP flag of _slp_vectorize, which is process-global state that worker threads
    # must not toggle while another thread compiles.
    with _slp_vectorize():
        out = one(groups[0])
    rest = groups[1:]
    nt = min(nt, len(rest))
    if nt <= 1:
        for g in rest:
            out.extend(one(g))
        return out
    with ThreadPoolExecutor(max_workers=nt, thread_name_prefix="tbi-batch") as ex:
        for res in ex.map(one, rest):
            out.extend(res)
    return out


def lane_entries(TM: np.ndarray, TC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nonzero entries of the mass and damping block rows per type, in the order the load sums them.

    Returns (NZ (n_entries, 4): column, row, M, C; nzs (n_types + 1,) int64: type t's entries are
    ``NZ[nzs[t]:nzs[t + 1]]``), entries by column then row (the order of
    :func:`~tbi_env.physics._generated_rhs.rhs_forward`), only those with M or C nonzero.
    """
    rows = []
    nzs = [0]
    for t in range(TM.shape[0]):
        for col in range(TM.shape[1]):
            for i in range(TM.shape[2]):
                m, c = TM[t, col, i], TC[t, col, i]
                if m != 0.0 or c != 0.0:
                    rows.append((float(col), float(i), m, c))
        nzs.append(len(rows))
    return np.array(rows, dtype=float).reshape(-1, 4), np.array(nzs, dtype=np.int64)


def _run_group(asm: Assembled, group: list[LaneInput], record_every: int, window: bool):
    """One call of :func:`lanes_kernel` for up to LANES passages (idle lanes fill a partial group)."""
    sm = asm.sm
    st, tr = sm.structure, sm.train
    ns = sm.layout.n_blocks * 4 + 8
    nveh = asm.model.train.n_vehicles
    nd = sm.veh_nd
    nc = len(sm.c_veh)
    x0w = np.asarray(group[0].x0w, dtype=float)
    nw = len(x0w)
    nsp = len(st.mid_bridge_dof)
    n_steps = np.full(LANES, -1, dtype=np.int64)
    speed = np.zeros(LANES)
    closs = np.zeros(LANES, dtype=np.bool_)
    rr_max = max(int(ln.n_steps) for ln in group)
    rr = np.zeros((rr_max + 1, LANES, nw))
    u = np.zeros(ns * LANES)
    qv = np.zeros((LANES, nveh, nd))
    uws = np.zeros((LANES, nc))
    Fall = np.zeros((LANES, nw))
    active = np.ones((LANES, nc), dtype=np.bool_)
    for k, ln in enumerate(group):
        r = np.asarray(ln.r, dtype=float)
        if r.shape != (ln.n_steps + 1, nw):
            raise ValueError(f"r has shape {r.shape}; expected (n_steps + 1, n_w) = {(ln.n_steps + 1, nw)}")
        n_steps[k] = int(ln.n_steps)
        speed[k] = float(ln.speed)
        closs[k] = bool(ln.contact_loss)
        rr[: ln.n_steps + 1, k] = r
        init = initial_state(asm, x0w, r[0], bool(ln.contact_loss))
        u[k::LANES] = init.u
        qv[k] = init.qv
        uws[k] = init.uws
        Fall[k] = init.Fall
        active[k] = init.active
    n_rec = rr_max // record_every + 1
    o = [np.zeros((LANES, n_rec, n)) for n in (nsp, nsp, nsp, nsp, nveh, nw, nw)]
    status = np.zeros(LANES, dtype=np.int64)
    fail_step = np.zeros(LANES, dtype=np.int64)
    factor, track = factor_track(asm, window)
    NZ, nzs = _entries(asm)
    lanes_kernel(
        factor, track, NZ, nzs, asm.VmT, asm.VcT, asm.AvT, asm.Hc, sm.c_veh, sm.c_dof, sm.body_local,
        tr.contact_index, tr.prescribed_force, float(asm.model.contact.hertz_stiffness),
        x0w, float(asm.dt), int(record_every), float(asm.model.solver.window_margin) if window else -1.0,
        LIMIT_U, divergence_force_limit(asm),
        speed, n_steps, closs, rr, qv, uws,
        u, np.zeros_like(u), np.zeros_like(u), np.zeros_like(qv), np.zeros_like(qv), np.zeros_like(qv), Fall, active,
        *o, status, fail_step,
    )
    res: list[KernelOutput | DivergenceError] = []
    for k, ln in enumerate(group):
        err = divergence_error(int(status[k]), int(fail_step[k]), asm.dt)
        if err is not None:
            res.append(err)
            continue
        nr = ln.n_steps // record_every + 1
        steps = np.arange(nr) * record_every
        h = [x[k, :nr].copy() for x in o]
        res.append(
            KernelOutput(
                time=steps * asm.dt,
                bridge_displacement=h[0],
                bridge_acceleration=h[1],
                rail_acceleration=h[2],
                rail_bridge_displacement=h[3],
                carbody_acceleration=h[4],
                contact_force=h[5],
                separation=h[6],
                record_steps=steps,
            )
        )
    return res


_ENTRIES: dict[int, tuple[object, tuple[np.ndarray, np.ndarray]]] = {}


def _entries(asm: Assembled) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lane_entries` of ``asm``'s block rows (cached on the static model object)."""
    sm = asm.sm
    hit = _ENTRIES.get(id(sm))
    if hit is None or hit[0] is not sm:
        hit = (sm, lane_entries(sm.TM, sm.TC))
        _ENTRIES[id(sm)] = hit
        while len(_ENTRIES) > 16:
            _ENTRIES.pop(next(iter(_ENTRIES)))
    return hit[1]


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
