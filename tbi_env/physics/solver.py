"""Fast TRBI time integration: a numba kernel around a once-factorised structure.

Algorithm (one Newmark average-acceleration step, no global iteration)
---------------------------------------------------------------------
The structure (rail + rail bed + spans) and the train are linear and time-invariant; only the
wheel-rail contact moves. With ``A = K + a0 M + a1 C`` of the structure, factorised once per
(model, dt) by a profile Cholesky (DOFs interleaved by position, half-bandwidth 7), each step:

1. effective loads ``b = M(a0 u + a2 v + a3 a) + C(a1 u + a4 v + a5 a)`` of structure and train
   (+ gravity on the train, + prescribed moving forces on the rail);
2. contact-free responses ``u0 = A⁻¹ b`` (one banded solve) and ``w0 = A_v⁻¹ b_v`` of the train;
3. the small contact problem for the forces ``F`` (n_wheelsets): the Hertz-spring compression after
   the step is ``δ = g0 − (G + H) F`` with ``g0 = N u0 + r(x_w) − y_w0``, the rail compliance
   ``G_jk = N_jᵀ A⁻¹ N_k`` (from a precomputed dense block of A⁻¹ on the rail DOFs) and the train
   compliance ``H = E A_v⁻¹ Eᵀ`` (constant). With contact loss the state is decided at the step end
   by exact complementarity: ``F = k_H max(δ, 0)`` for every wheelset, found by an active-set loop
   on this small system (block pivoting from the previous step's contact set; a projected
   Gauss-Seidel fallback if it ever cycles). A wheel in flight stays airborne until its
   compression becomes positive again (landing). Without contact loss ``F = k_H δ`` (tension allowed);
4. the structure update ``u = A⁻¹(b − Nᵀ F)`` (second banded solve) and the train update
   ``u_v = w0 + A_v⁻¹ Eᵀ F``; Newmark velocity and acceleration updates.

This is exactly the coupled Newmark step of the full system (the parity test checks it against the
sparse re-assemble-and-solve baseline in :mod:`tbi_env.physics.reference`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numba import njit

from tbi_env.physics.config import ModelConfig
from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.newmark import NewmarkCoefficients
from tbi_env.physics.structure import Profile, Structure, assemble
from tbi_env.physics.vehicles import TrainMatrices, train_matrices

# --------------------------------------------------------------------------------------------------
# profile (skyline) linear algebra


@njit(cache=True)
def profile_cholesky(first, ptr, vals):  # pragma: no cover - numba
    """In-place Cholesky L·Lᵀ of a profile matrix; returns (L values, 1/diag, status)."""
    n = first.shape[0]
    L = vals.copy()
    invd = np.empty(n)
    for i in range(n):
        fi = first[i]
        pi = ptr[i]
        for j in range(fi, i):
            fj = first[j]
            pj = ptr[j]
            k0 = fi if fi > fj else fj
            s = L[pi + j - fi]
            for k in range(k0, j):
                s -= L[pi + k - fi] * L[pj + k - fj]
            L[pi + j - fi] = s * invd[j]
        s = L[pi + i - fi]
        for k in range(fi, i):
            s -= L[pi + k - fi] * L[pi + k - fi]
        if not s > 0.0:
            return L, invd, i + 1
        d = math.sqrt(s)
        L[pi + i - fi] = d
        invd[i] = 1.0 / d
    return L, invd, 0


@njit(cache=True)
def profile_solve(first, ptr, L, invd, y):  # pragma: no cover - numba
    """Solve L·Lᵀ x = y in place (y becomes x)."""
    n = first.shape[0]
    for i in range(n):
        fi = first[i]
        pi = ptr[i] - fi
        s = y[i]
        for k in range(fi, i):
            s -= L[pi + k] * y[k]
        y[i] = s * invd[i]
    for i in range(n - 1, -1, -1):
        fi = first[i]
        pi = ptr[i] - fi
        x = y[i] * invd[i]
        y[i] = x
        for k in range(fi, i):
            y[k] -= L[pi + k] * x


@njit(cache=True)
def profile_symv2(first, ptr, Mv, Cv, w1, w2, out):  # pragma: no cover - numba
    """out = M w1 + C w2 for symmetric M, C in the same profile storage."""
    n = first.shape[0]
    for i in range(n):
        out[i] = 0.0
    for i in range(n):
        fi = first[i]
        pi = ptr[i] - fi
        x1 = w1[i]
        x2 = w2[i]
        s = Mv[pi + i] * x1 + Cv[pi + i] * x2
        for k in range(fi, i):
            m = Mv[pi + k]
            c = Cv[pi + k]
            s += m * w1[k] + c * w2[k]
            out[k] += m * x1 + c * x2
        out[i] += s


@njit(cache=True)
def _chol_solve_small(W, idx, m, g, out):  # pragma: no cover - numba
    """Solve W[idx,idx] x = g[idx] (SPD, m = len) by dense Cholesky; x into out[idx]."""
    Lm = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = W[idx[i], idx[j]]
            for k in range(j):
                s -= Lm[i, k] * Lm[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                Lm[i, i] = math.sqrt(s)
            else:
                Lm[i, j] = s / Lm[j, j]
    y = np.empty(m)
    for i in range(m):
        s = g[idx[i]]
        for k in range(i):
            s -= Lm[i, k] * y[k]
        y[i] = s / Lm[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= Lm[k, i] * y[k]
        y[i] = s / Lm[i, i]
    for i in range(m):
        out[idx[i]] = y[i]
    return True


@njit(cache=True)
def solve_contact(W, Wc, g0, active, contact_loss, F):  # pragma: no cover - numba
    """Contact forces F (n_c) with W = G + H + I/k_H and Wc = G + H.

    Without contact loss: W F = g0. With contact loss: the complementarity F ≥ 0, δ = g0 − Wc F,
    F = k_H max(δ, 0) (equivalently W_SS F_S = g0_S on the contact set S, δ ≤ 0 off it), by block
    pivoting from ``active`` (updated in place); PGS fallback. Returns the number of iterations
    (negative on failure).
    """
    n = g0.shape[0]
    idx = np.empty(n, dtype=np.int64)
    if not contact_loss:
        for i in range(n):
            idx[i] = i
            active[i] = True
        if not _chol_solve_small(W, idx, n, g0, F):
            return -1
        return 1
    for it in range(1, 60):
        m = 0
        for i in range(n):
            F[i] = 0.0
            if active[i]:
                idx[m] = i
                m += 1
        if m > 0:
            if not _chol_solve_small(W, idx, m, g0, F):
                return -1
        changed = False
        for i in range(n):
            if active[i]:
                if F[i] < 0.0:
                    active[i] = False
                    changed = True
            else:
                d = g0[i]
                for k in range(n):
                    d -= Wc[i, k] * F[k]
                if d > 0.0:
                    active[i] = True
                    changed = True
        if not changed:
            return it
    # fallback: projected Gauss-Seidel (converges for SPD W)
    for i in range(n):
        F[i] = max(F[i], 0.0)
    for sweep in range(100000):
        dmax = 0.0
        fmax = 1e-300
        for i in range(n):
            s = g0[i]
            for k in range(n):
                if k != i:
                    s -= W[i, k] * F[k]
            fn = s / W[i, i]
            if fn < 0.0:
                fn = 0.0
            dd = abs(fn - F[i])
            if dd > dmax:
                dmax = dd
            F[i] = fn
            if fn > fmax:
                fmax = fn
        if dmax <= 1e-15 * fmax:
            for i in range(n):
                active[i] = F[i] > 0.0
            return 1000 + sweep
    return -2


@njit(cache=True)
def passage_kernel(first, ptr, Lf, invd, Mp, Cp, rail_dof, x_nodes, Ginv,
                   Mv, Cv, Avinv, AvE, Hc, gv, wheel_dof, cidx, pres, body_dof,
                   kH, contact_loss, x0w, speed, dt, n_steps, rr, coef,
                   u, v, a, uv, vv, av, Fall, active,
                   mid_b, mid_r, rec_every,
                   o_bd, o_ba, o_ra, o_rel, o_cb, o_F, o_sep, limit_u, limit_F):  # pragma: no cover - numba
    """Run the passage; state arrays are updated in place. Returns (status, step).

    status 0: done; 1: diverged at ``step``; 2: contact problem failed at ``step``.
    """
    a0, a1, a2, a3, a4, a5, a6, a7 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5], coef[6], coef[7]
    ns = u.shape[0]
    nv = uv.shape[0]
    nw = x0w.shape[0]
    nc = wheel_dof.shape[0]
    nn = x_nodes.shape[0]
    n_spans = mid_b.shape[0]
    n_veh = body_dof.shape[0]
    w1 = np.empty(ns)
    w2 = np.empty(ns)
    bs = np.empty(ns)
    un = np.empty(ns)
    bv = np.empty(nv)
    v0 = np.empty(nv)
    g0 = np.empty(nc)
    Fc = np.zeros(nc)
    W = np.empty((nc, nc))
    Wc = np.empty((nc, nc))
    ew = np.zeros(nw, dtype=np.int64)
    Nw = np.zeros((nw, 4))
    onr = np.zeros(nw, dtype=np.bool_)
    xlo = x_nodes[0]
    xhi = x_nodes[nn - 1]
    for j in range(nw):  # initial element of each wheel
        e = 0
        while e < nn - 2 and x0w[j] > x_nodes[e + 1]:
            e += 1
        ew[j] = e
    rec = 0
    for step in range(0, n_steps + 1):
        t = step * dt
        # ---- wheel positions, elements and shape functions at t ----
        for j in range(nw):
            x = x0w[j] + speed * t
            e = ew[j]
            while e < nn - 2 and x > x_nodes[e + 1]:
                e += 1
            ew[j] = e
            if x >= xlo and x <= xhi:
                onr[j] = True
                l = x_nodes[e + 1] - x_nodes[e]
                xi = (x - x_nodes[e]) / l
                x2 = xi * xi
                x3 = x2 * xi
                Nw[j, 0] = 1.0 - 3.0 * x2 + 2.0 * x3
                Nw[j, 1] = l * (xi - 2.0 * x2 + x3)
                Nw[j, 2] = 3.0 * x2 - 2.0 * x3
                Nw[j, 3] = l * (x3 - x2)
            else:
                onr[j] = False
                for p in range(4):
                    Nw[j, p] = 0.0
        if step > 0:
            # ---- 1. effective loads ----
            for i in range(ns):
                w1[i] = a0 * u[i] + a2 * v[i] + a3 * a[i]
                w2[i] = a1 * u[i] + a4 * v[i] + a5 * a[i]
            profile_symv2(first, ptr, Mp, Cp, w1, w2, bs)
            for j in range(nw):
                if cidx[j] < 0 and onr[j]:
                    for p in range(4):
                        bs[rail_dof[2 * ew[j] + p]] -= pres[j] * Nw[j, p]
            for i in range(nv):
                s = gv[i]
                for k in range(nv):
                    s += Mv[i, k] * (a0 * uv[k] + a2 * vv[k] + a3 * av[k]) + Cv[i, k] * (a1 * uv[k] + a4 * vv[k] + a5 * av[k])
                bv[i] = s
            for i in range(nv):
                s = 0.0
                for k in range(nv):
                    s += Avinv[i, k] * bv[k]
                v0[i] = s
            # ---- 2. contact-free structure response ----
            for i in range(ns):
                un[i] = bs[i]
            profile_solve(first, ptr, Lf, invd, un)
            # ---- 3. contact problem ----
            for j in range(nw):
                c = cidx[j]
                if c < 0:
                    continue
                s = rr[step, j] - v0[wheel_dof[c]]
                if onr[j]:
                    b0 = 2 * ew[j]
                    for p in range(4):
                        s += Nw[j, p] * un[rail_dof[b0 + p]]
                g0[c] = s
            for j in range(nw):
                c = cidx[j]
                if c < 0:
                    continue
                for jj in range(nw):
                    d = cidx[jj]
                    if d < 0:
                        continue
                    s = Hc[c, d]
                    if onr[j] and onr[jj]:
                        bj = 2 * ew[j]
                        bk = 2 * ew[jj]
                        for p in range(4):
                            q0 = 0.0
                            for q in range(4):
                                q0 += Ginv[bj + p, bk + q] * Nw[jj, q]
                            s += Nw[j, p] * q0
                    Wc[c, d] = s
                    W[c, d] = s
                W[c, c] += 1.0 / kH
            if nc > 0:
                it = solve_contact(W, Wc, g0, active, contact_loss, Fc)
                if it < 0:
                    return 2, step
            # ---- 4. updates ----
            for j in range(nw):
                c = cidx[j]
                f = pres[j] if c < 0 else Fc[c]
                Fall[j] = f
                if c >= 0 and onr[j]:
                    b0 = 2 * ew[j]
                    for p in range(4):
                        bs[rail_dof[b0 + p]] -= f * Nw[j, p]
            profile_solve(first, ptr, Lf, invd, bs)
            for i in range(ns):
                an = a0 * (bs[i] - u[i]) - a2 * v[i] - a3 * a[i]
                v[i] = v[i] + a6 * a[i] + a7 * an
                a[i] = an
                u[i] = bs[i]
            for i in range(nv):
                s = v0[i]
                for c in range(nc):
                    s += AvE[i, c] * Fc[c]
                an = a0 * (s - uv[i]) - a2 * vv[i] - a3 * av[i]
                vv[i] = vv[i] + a6 * av[i] + a7 * an
                av[i] = an
                uv[i] = s
            # ---- divergence check ----
            bad = False
            for j in range(nw):
                if not abs(Fall[j]) < limit_F:
                    bad = True
            for i in range(nv):
                if not abs(uv[i]) < limit_u:
                    bad = True
            for s_ in range(n_spans):
                if not abs(u[mid_b[s_]]) < limit_u:
                    bad = True
            if bad:
                return 1, step
        # ---- record ----
        if step % rec_every == 0:
            for s_ in range(n_spans):
                o_bd[rec, s_] = u[mid_b[s_]]
                o_ba[rec, s_] = a[mid_b[s_]]
                o_ra[rec, s_] = a[mid_r[s_]]
                o_rel[rec, s_] = u[mid_r[s_]] - u[mid_b[s_]]
            for k in range(n_veh):
                o_cb[rec, k] = av[body_dof[k]] if body_dof[k] >= 0 else 0.0
            for j in range(nw):
                o_F[rec, j] = Fall[j]
                c = cidx[j]
                if c >= 0:
                    yr = 0.0
                    if onr[j]:
                        b0 = 2 * ew[j]
                        for p in range(4):
                            yr += Nw[j, p] * u[rail_dof[b0 + p]]
                    o_sep[rec, j] = uv[wheel_dof[c]] - yr - rr[step, j]
                else:
                    o_sep[rec, j] = 0.0
            rec += 1
    return 0, n_steps


# --------------------------------------------------------------------------------------------------
# orchestration


@dataclass(frozen=True, kw_only=True)
class Assembled:
    """Everything that depends only on (model, dt): matrices, factors, compliances."""

    model: ModelConfig
    dt: float
    structure: Structure
    train: TrainMatrices
    coef: np.ndarray  # (8,) Newmark a0..a7
    first: np.ndarray
    ptr: np.ndarray
    Lf: np.ndarray  # profile Cholesky factor of A = K + a0 M + a1 C
    invd: np.ndarray
    Mp: np.ndarray
    Cp: np.ndarray
    Ginv: np.ndarray  # (n_rail_dof, n_rail_dof) block of A⁻¹ on the rail DOFs
    Avinv: np.ndarray  # (n_v, n_v) inverse of the train's effective matrix
    AvE: np.ndarray  # (n_v, n_c) = Avinv[:, wheel_dof]
    Hc: np.ndarray  # (n_c, n_c) = Avinv[wheel_dof][:, wheel_dof]


@dataclass(frozen=True, kw_only=True)
class StaticModel:
    """Model-only data: structure, train, stiffness factor for the static equilibrium."""

    model: ModelConfig
    structure: Structure
    train: TrainMatrices
    first: np.ndarray
    ptr: np.ndarray
    Kf: np.ndarray
    Kinvd: np.ndarray
    Mp: np.ndarray
    Cp: np.ndarray


_STATIC_CACHE: OrderedDict = OrderedDict()
_DYN_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 4


def _cached(cache: OrderedDict, key, build):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    val = build()
    cache[key] = val
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return val


def static_model(model: ModelConfig) -> StaticModel:
    """Assembled structure and train of ``model`` (cached)."""

    def build() -> StaticModel:
        st = assemble(model)
        tr = train_matrices(model.train, model.solver.gravity)
        A = (st.K + st.M + st.C).tocsr()  # union pattern
        first, ptr = Profile.pattern(A)
        Kp = Profile.from_sparse(st.K, first, ptr).values
        Mp = Profile.from_sparse(st.M, first, ptr).values
        Cp = Profile.from_sparse(st.C, first, ptr).values
        Kf, Kinvd, status = profile_cholesky(first, ptr, Kp)
        if status:
            raise ValueError(f"model {model.name!r}: the structure stiffness is singular at DOF {status - 1} "
                             "(check the supports and the rail bed)")
        return StaticModel(model=model, structure=st, train=tr, first=first, ptr=ptr, Kf=Kf, Kinvd=Kinvd,
                           Mp=Mp, Cp=Cp)

    return _cached(_STATIC_CACHE, model, build)


def assembled(model: ModelConfig, dt: float) -> Assembled:
    """Factorised effective matrices of ``model`` at step ``dt`` (cached on (model, dt))."""

    def build() -> Assembled:
        sm = static_model(model)
        co = np.array(NewmarkCoefficients(dt=dt).a)
        a0, a1 = co[0], co[1]
        Ap = sm.Mp * a0 + sm.Cp * a1
        Kp = Profile.from_sparse(sm.structure.K, sm.first, sm.ptr).values
        Ap = Ap + Kp
        Lf, invd, status = profile_cholesky(sm.first, sm.ptr, Ap)
        if status:
            raise ValueError(f"model {model.name!r}: effective matrix not positive definite at DOF {status - 1}")
        Ginv = _rail_inverse_block(sm.first, sm.ptr, Lf, invd, sm.structure.rail_dof_flat)
        tr = sm.train
        if tr.n_dof:
            Av = tr.K + a0 * tr.M + a1 * tr.C
            Avinv = np.linalg.inv(Av)
        else:
            Avinv = np.zeros((0, 0))
        AvE = np.ascontiguousarray(Avinv[:, tr.wheel_dof]) if tr.n_dof else np.zeros((0, 0))
        Hc = np.ascontiguousarray(Avinv[np.ix_(tr.wheel_dof, tr.wheel_dof)]) if tr.n_dof else np.zeros((0, 0))
        return Assembled(model=model, dt=dt, structure=sm.structure, train=tr, coef=co, first=sm.first,
                         ptr=sm.ptr, Lf=Lf, invd=invd, Mp=sm.Mp, Cp=sm.Cp, Ginv=Ginv, Avinv=Avinv, AvE=AvE, Hc=Hc)

    return _cached(_DYN_CACHE, (model, float(dt)), build)


@njit(cache=True)
def _rail_inverse_block_kernel(first, ptr, L, invd, rdof, out):  # pragma: no cover - numba
    n = first.shape[0]
    m = rdof.shape[0]
    y = np.empty(n)
    for c in range(m):
        for i in range(n):
            y[i] = 0.0
        y[rdof[c]] = 1.0
        profile_solve(first, ptr, L, invd, y)
        for r in range(m):
            out[r, c] = y[rdof[r]]


def _rail_inverse_block(first, ptr, L, invd, rdof) -> np.ndarray:
    out = np.empty((rdof.shape[0], rdof.shape[0]))
    _rail_inverse_block_kernel(first, ptr, L, invd, rdof.astype(np.int64), out)
    return out


def static_equilibrium(sm: StaticModel, x_w: np.ndarray, r_w: np.ndarray) -> dict[str, np.ndarray]:
    """Static equilibrium of the train standing at wheel positions ``x_w`` on irregularity ``r_w``.

    Solves K_s u_s = −Nᵀ F, K_v u_v = g + Eᵀ F, F = k_H max(N u_s + r − E u_v, 0) (active set).
    Structure self-weight is not included: displacements are train-induced.

    Returns dict with u (n_s,), uv (n_v,), F (n_w,) [N], active (n_c,) bool.
    """
    st, tr = sm.structure, sm.train
    kH = sm.model.contact.hertz_stiffness
    e, N, on = st.rail_row(x_w)
    nw = len(x_w)
    ns = st.n_dof
    cols = np.zeros((nw, ns))
    Z = np.zeros((ns, nw))
    for j in range(nw):
        if on[j]:
            d = st.rail_dof_flat[2 * e[j]:2 * e[j] + 4]
            cols[j, d] = N[j]
            z = cols[j].copy()
            profile_solve(sm.first, sm.ptr, sm.Kf, sm.Kinvd, z)
            Z[:, j] = z
    Gs = cols @ Z  # (nw, nw) static rail compliance at the wheels
    ci = tr.contact_index
    cw = np.flatnonzero(ci >= 0)
    pw = np.flatnonzero(ci < 0)
    nc = len(cw)
    nv = tr.n_dof
    Fp = tr.prescribed_force[pw]
    active = np.ones(nc, dtype=bool)
    uv = np.zeros(nv)
    Fc = np.zeros(nc)
    if nc:
        E = np.zeros((nc, nv))
        E[np.arange(nc), tr.wheel_dof] = 1.0
        rhs_c = r_w[cw] - Gs[np.ix_(cw, pw)] @ Fp
        for _ in range(50):
            S = np.flatnonzero(active)
            nS = len(S)
            Msys = np.zeros((nv + nS, nv + nS))
            Msys[:nv, :nv] = tr.K
            Msys[:nv, nv:] = -E[S].T
            Msys[nv:, :nv] = E[S]
            Msys[nv:, nv:] = np.eye(nS) / kH + Gs[np.ix_(cw[S], cw[S])]
            rhs = np.concatenate([tr.gravity, rhs_c[S]])
            try:
                sol = np.linalg.solve(Msys, rhs)
            except np.linalg.LinAlgError as exc:
                raise ValueError("no static equilibrium: a vehicle would have no wheel on the track") from exc
            uv = sol[:nv]
            Fc = np.zeros(nc)
            Fc[S] = sol[nv:]
            delta = rhs_c - Gs[np.ix_(cw, cw)] @ Fc - E @ uv
            new = np.where(active, Fc >= 0.0, delta > 0.0)
            if np.array_equal(new, active):
                break
            active = new
    Fall = np.zeros(nw)
    Fall[cw] = Fc
    Fall[pw] = Fp
    u = -(Z @ Fall)
    return {"u": u, "uv": uv, "F": Fall, "active": active}


@dataclass(frozen=True, kw_only=True)
class KernelOutput:
    time: np.ndarray
    bridge_displacement: np.ndarray
    bridge_acceleration: np.ndarray
    rail_acceleration: np.ndarray
    rail_bridge_displacement: np.ndarray
    carbody_acceleration: np.ndarray
    contact_force: np.ndarray
    separation: np.ndarray
    record_steps: np.ndarray


LIMIT_U = 10.0  # [m] an absurd displacement: the run diverged
LIMIT_F_FACTOR = 1e4  # [-] times the largest static wheel load


def run_passage(asm: Assembled, *, speed: float, x0w: np.ndarray, n_steps: int, r: np.ndarray,
                contact_loss: bool, record_every: int = 1) -> KernelOutput:
    """Integrate one passage with the fast kernel.

    Parameters
    ----------
    asm : assembled model at step dt; speed : train speed [m/s]; x0w : (n_w,) wheel positions at t=0 [m];
    n_steps : number of steps; r : (n_steps+1, n_w) irregularity under each wheel at each step [m];
    contact_loss : allow loss of contact; record_every : record every k-th step.
    """
    sm = static_model(asm.model)
    st, tr = asm.structure, asm.train
    eq = static_equilibrium(sm, x0w, r[0])
    u = eq["u"].copy()
    v = np.zeros_like(u)
    a = np.zeros_like(u)
    uv = eq["uv"].copy()
    vv = np.zeros_like(uv)
    av = np.zeros_like(uv)
    Fall = eq["F"].copy()
    active = eq["active"].copy() if contact_loss else np.ones(len(tr.wheel_dof), dtype=bool)
    n_rec = n_steps // record_every + 1
    nsp = len(st.mid_bridge_dof)
    nveh = len(tr.body_dof)
    nw = len(x0w)
    out = {k: np.zeros((n_rec, nsp)) for k in ("bd", "ba", "ra", "rel")}
    o_cb = np.zeros((n_rec, nveh))
    o_F = np.zeros((n_rec, nw))
    o_sep = np.zeros((n_rec, nw))
    limit_F = LIMIT_F_FACTOR * max(1.0, float(np.max(np.abs(tr.static_wheel_loads))))
    status, step = passage_kernel(
        asm.first, asm.ptr, asm.Lf, asm.invd, asm.Mp, asm.Cp, st.rail_dof_flat, st.x_nodes, asm.Ginv,
        np.ascontiguousarray(tr.M), np.ascontiguousarray(tr.C), asm.Avinv, asm.AvE, asm.Hc, tr.gravity,
        tr.wheel_dof, tr.contact_index, tr.prescribed_force, tr.body_dof,
        float(asm.model.contact.hertz_stiffness), bool(contact_loss), np.asarray(x0w, dtype=float), float(speed),
        float(asm.dt), int(n_steps), np.ascontiguousarray(r, dtype=float), asm.coef,
        u, v, a, uv, vv, av, Fall, active, st.mid_bridge_dof, st.mid_rail_dof, int(record_every),
        out["bd"], out["ba"], out["ra"], out["rel"], o_cb, o_F, o_sep, LIMIT_U, limit_F)
    if status == 1:
        raise DivergenceError("TRBI time integration diverged: non-finite or absurd state", step=int(step),
                              time=float(step * asm.dt))
    if status == 2:
        raise DivergenceError("TRBI contact problem could not be solved", step=int(step), time=float(step * asm.dt))
    steps = np.arange(n_rec) * record_every
    return KernelOutput(time=steps * asm.dt, bridge_displacement=out["bd"], bridge_acceleration=out["ba"],
                        rail_acceleration=out["ra"], rail_bridge_displacement=out["rel"],
                        carbody_acceleration=o_cb, contact_force=o_F, separation=o_sep, record_steps=steps)
