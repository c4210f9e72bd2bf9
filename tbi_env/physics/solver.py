"""Fast TRBI time integration: a numba kernel around a once-factorised structure.

Algorithm (one Newmark average-acceleration step, no global iteration)
---------------------------------------------------------------------
The structure (rail + rail bed + spans) and the train are linear and time-invariant; only the
wheel-rail contact moves. With ``A = K + a0 M + a1 C`` of the structure, factorised once per
(model, dt) by a block-tridiagonal Cholesky (DOFs interleaved by position in 4 × 4 blocks: one
bridge position, or two embankment rail nodes, per block), each step:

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

Implementation notes (speed, H6): the effective load is generated straight-line block code
compiled with LLVM's SLP vectoriser (4 SIMD lanes = the 4 rows of a block; numba leaves SLP off by
default, :func:`_slp_vectorize` turns it on for these kernels only); blocks holding two embankment
rail nodes skip the structurally zero columns of their block rows and of E_b, F_b (exact zeros);
the backward sweep of step 2 runs only from the window front down to the rearmost wheel in contact
(all the contact problem reads), and the forward sweep of step 4 restarts at that wheel (below it
``b − Nᵀ F = b``); the last backward sweep is fused with the Newmark update. The sweeps subtract
the coupling terms as a chain of fused multiply-adds (shorter latency): results equal the earlier
kernel to rounding (≈ 1e-12 relative in contact forces).

Implementation notes (speed, H7): the hot loops index with unsigned integers (numba adds a
negative-index test per access for signed ones that LLVM cannot remove when the loop bound is a
run-time value: ~20 % of a backward sweep); the forward sweep reads Dinv_b and E_b stored by
columns (:func:`forward_arrays`) so that ``Dinv_b src_b`` is SIMD work off the recurrence; the
contact matrix is assembled from a zero-padded band (no per-entry bounds tests, pairs beyond the
band skipped: exact zeros), reading a pair's block from the rows of the wheel that kept its
element (in cache); the contact solve is a right-looking Cholesky without per-step allocations;
the train's contact-free response is ``q + (A_v⁻¹M_v) w1 + (A_v⁻¹C_v) w2`` with hoisted w1, w2.
Results equal the H6 kernel to rounding (contact force ≤ 1e-11, car body ≤ 1e-9 relative).

This is exactly the coupled Newmark step of the full system (the parity test checks it against the
sparse re-assemble-and-solve baseline in :mod:`tbi_env.physics.reference`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from tbi_env.physics.config import ModelConfig
from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.newmark import NewmarkCoefficients
from tbi_env.physics.structure import Structure, assemble
from tbi_env.physics.vehicles import TrainMatrices, train_matrices

# --------------------------------------------------------------------------------------------------
# block-tridiagonal (4 × 4 blocks) linear algebra: the structure matrices in position order

BS = 4  # block size
# unsigned index constants: numba handles negative indices for signed ones (a compare and select per access)
_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U3 = np.uint64(3)
_U4 = np.uint64(4)


@dataclass(frozen=True, kw_only=True)
class BlockLayout:
    """Map of the structure DOFs onto a block-tridiagonal layout of 4 × 4 blocks.

    Each block holds the DOFs of one bridge position (rail w, θ + bridge DOFs, ≤ 4) or of two
    consecutive embankment rail nodes; unused slots are padding (identity in the factor, zero in
    M, C, K). ``pos[d]`` is the padded index (block·4 + slot) of structure DOF ``d``.
    """

    pos: np.ndarray  # (n_dof,) int64
    n_blocks: int
    pad: np.ndarray  # (n_blocks·4,) bool, True for a padding slot
    node_block: np.ndarray  # (n_nodes,) block of each rail node


def block_layout(st: Structure) -> BlockLayout:
    n_nodes = len(st.x_nodes)
    starts = np.append(st.rail_dof[:, 0], st.n_dof)
    counts = np.diff(starts)
    pos = np.empty(st.n_dof, dtype=np.int64)
    node_block = np.empty(n_nodes, dtype=np.int64)
    b = 0
    i = 0
    used = []
    while i < n_nodes:
        if counts[i] > 2 or i + 1 >= n_nodes or counts[i + 1] > 2:
            members = [i]
        else:
            members = [i, i + 1]
        slot = 0
        for k in members:
            node_block[k] = b
            for d in range(starts[k], starts[k + 1]):
                pos[d] = b * BS + slot
                slot += 1
        if slot > BS:
            raise ValueError(f"more than {BS} DOFs at rail node {i}")
        used.append(slot)
        b += 1
        i += len(members)
    pad = np.ones(b * BS, dtype=bool)
    pad[pos] = False
    return BlockLayout(pos=pos, n_blocks=b, pad=pad, node_block=node_block)


def to_blocks(mat, lay: BlockLayout, pad_diag: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(diag (nb,4,4), lower (nb,4,4)) blocks of a symmetric sparse matrix; lower[b] = A[b, b-1]."""
    coo = mat.tocoo()
    r = lay.pos[coo.row]
    c = lay.pos[coo.col]
    br, bc = r // BS, c // BS
    if np.any(np.abs(br - bc) > 1):
        raise ValueError("matrix is not block tridiagonal in the block layout")
    D = np.zeros((lay.n_blocks, BS, BS))
    Lo = np.zeros((lay.n_blocks, BS, BS))
    m = br == bc
    np.add.at(D, (br[m], r[m] % BS, c[m] % BS), coo.data[m])
    m = br == bc + 1
    np.add.at(Lo, (br[m], r[m] % BS, c[m] % BS), coo.data[m])
    if pad_diag:
        idx = np.flatnonzero(lay.pad)
        D[idx // BS, idx % BS, idx % BS] = pad_diag
    return D, Lo


@njit(cache=True)
def block_cholesky(D, Lo):  # pragma: no cover - numba
    """A = L Lᵀ for block-tridiagonal A; returns (Dinv = L_bb⁻¹ (nb,4,4), B = L_b,b-1 (nb,4,4), status)."""
    nb = D.shape[0]
    Dinv = np.zeros((nb, 4, 4))
    B = np.zeros((nb, 4, 4))
    S = np.empty((4, 4))
    Lb = np.zeros((4, 4))
    for b in range(nb):
        for i in range(4):
            for j in range(4):
                S[i, j] = D[b, i, j]
        if b > 0:
            # B_b = A_b,b-1 L_{b-1}^-T = Lo_b Dinv_{b-1}^T
            for i in range(4):
                for j in range(4):
                    s = 0.0
                    for k in range(4):
                        s += Lo[b, i, k] * Dinv[b - 1, j, k]
                    B[b, i, j] = s
            for i in range(4):
                for j in range(4):
                    s = 0.0
                    for k in range(4):
                        s += B[b, i, k] * B[b, j, k]
                    S[i, j] -= s
        for i in range(4):
            for j in range(4):
                Lb[i, j] = 0.0
        for i in range(4):
            for j in range(i + 1):
                s = S[i, j]
                for k in range(j):
                    s -= Lb[i, k] * Lb[j, k]
                if i == j:
                    if not s > 0.0:
                        return Dinv, B, b + 1
                    Lb[i, i] = math.sqrt(s)
                else:
                    Lb[i, j] = s / Lb[j, j]
        # inverse of the lower-triangular Lb
        for j in range(4):
            Dinv[b, j, j] = 1.0 / Lb[j, j]
            for i in range(j + 1, 4):
                s = 0.0
                for k in range(j, i):
                    s -= Lb[i, k] * Dinv[b, k, j]
                Dinv[b, i, j] = s / Lb[i, i]
    return Dinv, B, 0


@njit(cache=True)
def block_solve(Dinv, B, y, lo, hi):  # pragma: no cover - numba
    """Solve L Lᵀ x = y in place on blocks lo..hi (state outside treated as zero)."""
    t = np.empty(4)
    # forward: y_b = Dinv_b (y_b - B_b y_{b-1})
    for b in range(lo, hi + 1):
        o = 4 * b
        if b > lo:
            p = o - 4
            for i in range(4):
                t[i] = y[o + i] - (
                    B[b, i, 0] * y[p] + B[b, i, 1] * y[p + 1] + B[b, i, 2] * y[p + 2] + B[b, i, 3] * y[p + 3]
                )
        else:
            for i in range(4):
                t[i] = y[o + i]
        for i in range(4):
            y[o + i] = (
                Dinv[b, i, 0] * t[0] + Dinv[b, i, 1] * t[1] + Dinv[b, i, 2] * t[2] + Dinv[b, i, 3] * t[3]
            )
    # backward: x_b = Dinv_b^T (y_b - B_{b+1}^T x_{b+1})
    for b in range(hi, lo - 1, -1):
        o = 4 * b
        if b < hi:
            q = o + 4
            for i in range(4):
                t[i] = y[o + i] - (
                    B[b + 1, 0, i] * y[q]
                    + B[b + 1, 1, i] * y[q + 1]
                    + B[b + 1, 2, i] * y[q + 2]
                    + B[b + 1, 3, i] * y[q + 3]
                )
        else:
            for i in range(4):
                t[i] = y[o + i]
        for i in range(4):
            y[o + i] = (
                Dinv[b, 0, i] * t[0] + Dinv[b, 1, i] * t[1] + Dinv[b, 2, i] * t[2] + Dinv[b, 3, i] * t[3]
            )


@njit(cache=True)
def block_solve_columns(Dinv, B, Y, lo, hi):  # pragma: no cover - numba
    """:func:`block_solve` of every column of Y (n_pad, m) in place, with the same operations per
    column (bit for bit the same results), the m columns in the innermost (SIMD) loop."""
    m = Y.shape[1]
    t = np.empty((4, m))
    for b in range(lo, hi + 1):
        o = 4 * b
        if b > lo:
            p = o - 4
            for i in range(4):
                for j in range(m):
                    t[i, j] = Y[o + i, j] - (
                        B[b, i, 0] * Y[p, j] + B[b, i, 1] * Y[p + 1, j] + B[b, i, 2] * Y[p + 2, j] + B[b, i, 3] * Y[p + 3, j]
                    )
        else:
            for i in range(4):
                for j in range(m):
                    t[i, j] = Y[o + i, j]
        for i in range(4):
            for j in range(m):
                Y[o + i, j] = (
                    Dinv[b, i, 0] * t[0, j] + Dinv[b, i, 1] * t[1, j] + Dinv[b, i, 2] * t[2, j] + Dinv[b, i, 3] * t[3, j]
                )
    for b in range(hi, lo - 1, -1):
        o = 4 * b
        if b < hi:
            q = o + 4
            for i in range(4):
                for j in range(m):
                    t[i, j] = Y[o + i, j] - (
                        B[b + 1, 0, i] * Y[q, j]
                        + B[b + 1, 1, i] * Y[q + 1, j]
                        + B[b + 1, 2, i] * Y[q + 2, j]
                        + B[b + 1, 3, i] * Y[q + 3, j]
                    )
        else:
            for i in range(4):
                for j in range(m):
                    t[i, j] = Y[o + i, j]
        for i in range(4):
            for j in range(m):
                Y[o + i, j] = (
                    Dinv[b, 0, i] * t[0, j] + Dinv[b, 1, i] * t[1, j] + Dinv[b, 2, i] * t[2, j] + Dinv[b, 3, i] * t[3, j]
                )


def fast_factor_arrays(Dinv: np.ndarray, B: np.ndarray) -> np.ndarray:
    """FD (nb, 3, 4, 4) = [Dinv_b, E_b = Dinv_b B_b, F_b = Dinv_bᵀ B_{b+1}ᵀ] of the sweeps."""
    FD = np.zeros((Dinv.shape[0], 3, 4, 4))
    FD[:, 0] = np.tril(Dinv)
    FD[1:, 1] = np.einsum("bij,bjk->bik", Dinv[1:], B[1:])
    FD[:-1, 2] = np.einsum("bji,bkj->bik", Dinv[:-1], B[1:])
    return FD


def block_types(RM: np.ndarray, RC: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique (M, C) block rows: (TM (n_types, 12, 4), TC, btype (nb,)) with RM[b] = TM[btype[b]]."""
    keys: dict[bytes, int] = {}
    btype = np.empty(RM.shape[0], dtype=np.int64)
    reps = []
    for b in range(RM.shape[0]):
        k = RM[b].tobytes() + RC[b].tobytes()
        if k not in keys:
            keys[k] = len(reps)
            reps.append(b)
        btype[b] = keys[k]
    return np.ascontiguousarray(RM[reps]), np.ascontiguousarray(RC[reps]), btype


def row_blocks(Dg: np.ndarray, Lo: np.ndarray) -> np.ndarray:
    """(nb, 12, 4) transposed block rows [A_b,b−1 | A_bb | A_b,b+1] of a block-tridiagonal symmetric A."""
    nb = Dg.shape[0]
    R = np.zeros((nb, 4, 12))
    R[1:, :, 0:4] = Lo[1:]
    R[:, :, 4:8] = Dg
    R[:-1, :, 8:12] = np.transpose(Lo[1:], (0, 2, 1))
    return np.ascontiguousarray(np.transpose(R, (0, 2, 1)))


@njit(cache=True, inline="always")
def _chol_solve_small(W, idx, m, g, out, Lm, y, col, rd):  # pragma: no cover - numba
    """Solve W[idx,idx] x = g[idx] (SPD, m = len) by dense Cholesky; x into out[idx].

    Lm (≥ m × m), y, col and rd (≥ m; rd: reciprocal diagonal of the factor) are work arrays (every
    entry read is written first).
    Right-looking (outer-product) order: after each column of the factor, the trailing rows are
    updated by independent, contiguous multiply-adds (the row-by-row inner-product form is a chain
    of dependent operations, slow for this latency-bound small solve); the triangular solves
    likewise. Factor entries accumulate their terms in the same order as the inner-product form
    (the back substitution in reverse order), scaled by the reciprocal of the diagonal; updates by
    an exact-zero factor entry (wheels of different vehicles beyond the compliance band) are
    skipped, which changes no sum.
    """
    um = np.uint64(m)
    for i in range(um):
        ii = np.uint64(idx[i])
        for k in range(i + _U1):
            Lm[i, k] = W[ii, np.uint64(idx[k])]
        y[i] = g[ii]
    for j in range(um):
        d = Lm[j, j]
        if not d > 0.0:
            return False
        ljj = math.sqrt(d)
        Lm[j, j] = ljj
        rj = 1.0 / ljj
        rd[j] = rj
        for i in range(j + _U1, um):
            lij = Lm[i, j] * rj
            Lm[i, j] = lij
            col[i] = lij
        for i in range(j + _U1, um):
            lij = col[i]
            if lij != 0.0:  # an exact zero: subtracting 0 · x changes nothing
                for k in range(j + _U1, i + _U1):
                    Lm[i, k] -= lij * col[k]
    # forward substitution L z = g (z in y), column by column
    for j in range(um):
        zj = y[j] * rd[j]
        y[j] = zj
        for i in range(j + _U1, um):
            y[i] -= Lm[i, j] * zj
    # back substitution Lᵀ x = z (x in y), row by row of Lᵀ from the bottom
    for j_ in range(um):
        j = um - _U1 - j_
        xj = y[j] * rd[j]
        y[j] = xj
        for i in range(j):
            y[i] -= Lm[j, i] * xj
    for i in range(um):
        out[np.uint64(idx[i])] = y[i]
    return True


@njit(cache=True, inline="always")
def solve_contact(W, g0, active, contact_loss, F, idx, Lw, yw, rw, dw):  # pragma: no cover - numba
    """Contact forces F (n_c) with W = G + H + I/k_H; idx (n_c), Lw (n_c, n_c), yw, rw, dw (n_c) are work arrays.

    Without contact loss: W F = g0. With contact loss: the complementarity F ≥ 0, δ = g0 − (G + H) F,
    F = k_H max(δ, 0) (equivalently W_SS F_S = g0_S on the contact set S, δ ≤ 0 off it), by block
    pivoting from ``active`` (updated in place); PGS fallback. Returns the number of iterations
    (negative on failure). δ of a wheel off the contact set is ``g0_i − Σ_k W_ik F_k``: its own
    F_i is 0, so the diagonal 1/k_H contributes an exact zero (the same sum as with G + H).
    """
    n = g0.shape[0]
    if not contact_loss:
        for i in range(n):
            idx[i] = i
            active[i] = True
        if not _chol_solve_small(W, idx, n, g0, F, Lw, yw, rw, dw):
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
            if not _chol_solve_small(W, idx, m, g0, F, Lw, yw, rw, dw):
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
                    d -= W[i, k] * F[k]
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


@njit(cache=True, fastmath={"contract"}, inline="always")
def rhs_full(TM, TC, segs, w1, w2, fx, bs, lo, hi):  # pragma: no cover - numba
    """``bs = M w1 + C w2 + fx`` on the runs of ``segs`` with ``segs[:, 3] == 0`` (block-row columns 0..11).

    Generated straight-line code (4 independent row sums, coefficients of a run hoisted): with
    SLP vectorisation (see :func:`_slp_vectorize`) the 4 rows of a block become one SIMD lane each.
    """
    for sg in range(segs.shape[0]):
        if segs[sg, 3] != 0:
            continue
        s = max(segs[sg, 0], lo)
        e = min(segs[sg, 1], hi + 1)
        if s >= e:
            continue
        t = segs[sg, 2]
        m0_0 = TM[t, 0, 0]
        c0_0 = TC[t, 0, 0]
        m0_1 = TM[t, 0, 1]
        c0_1 = TC[t, 0, 1]
        m0_2 = TM[t, 0, 2]
        c0_2 = TC[t, 0, 2]
        m0_3 = TM[t, 0, 3]
        c0_3 = TC[t, 0, 3]
        m1_0 = TM[t, 1, 0]
        c1_0 = TC[t, 1, 0]
        m1_1 = TM[t, 1, 1]
        c1_1 = TC[t, 1, 1]
        m1_2 = TM[t, 1, 2]
        c1_2 = TC[t, 1, 2]
        m1_3 = TM[t, 1, 3]
        c1_3 = TC[t, 1, 3]
        m2_0 = TM[t, 2, 0]
        c2_0 = TC[t, 2, 0]
        m2_1 = TM[t, 2, 1]
        c2_1 = TC[t, 2, 1]
        m2_2 = TM[t, 2, 2]
        c2_2 = TC[t, 2, 2]
        m2_3 = TM[t, 2, 3]
        c2_3 = TC[t, 2, 3]
        m3_0 = TM[t, 3, 0]
        c3_0 = TC[t, 3, 0]
        m3_1 = TM[t, 3, 1]
        c3_1 = TC[t, 3, 1]
        m3_2 = TM[t, 3, 2]
        c3_2 = TC[t, 3, 2]
        m3_3 = TM[t, 3, 3]
        c3_3 = TC[t, 3, 3]
        m4_0 = TM[t, 4, 0]
        c4_0 = TC[t, 4, 0]
        m4_1 = TM[t, 4, 1]
        c4_1 = TC[t, 4, 1]
        m4_2 = TM[t, 4, 2]
        c4_2 = TC[t, 4, 2]
        m4_3 = TM[t, 4, 3]
        c4_3 = TC[t, 4, 3]
        m5_0 = TM[t, 5, 0]
        c5_0 = TC[t, 5, 0]
        m5_1 = TM[t, 5, 1]
        c5_1 = TC[t, 5, 1]
        m5_2 = TM[t, 5, 2]
        c5_2 = TC[t, 5, 2]
        m5_3 = TM[t, 5, 3]
        c5_3 = TC[t, 5, 3]
        m6_0 = TM[t, 6, 0]
        c6_0 = TC[t, 6, 0]
        m6_1 = TM[t, 6, 1]
        c6_1 = TC[t, 6, 1]
        m6_2 = TM[t, 6, 2]
        c6_2 = TC[t, 6, 2]
        m6_3 = TM[t, 6, 3]
        c6_3 = TC[t, 6, 3]
        m7_0 = TM[t, 7, 0]
        c7_0 = TC[t, 7, 0]
        m7_1 = TM[t, 7, 1]
        c7_1 = TC[t, 7, 1]
        m7_2 = TM[t, 7, 2]
        c7_2 = TC[t, 7, 2]
        m7_3 = TM[t, 7, 3]
        c7_3 = TC[t, 7, 3]
        m8_0 = TM[t, 8, 0]
        c8_0 = TC[t, 8, 0]
        m8_1 = TM[t, 8, 1]
        c8_1 = TC[t, 8, 1]
        m8_2 = TM[t, 8, 2]
        c8_2 = TC[t, 8, 2]
        m8_3 = TM[t, 8, 3]
        c8_3 = TC[t, 8, 3]
        m9_0 = TM[t, 9, 0]
        c9_0 = TC[t, 9, 0]
        m9_1 = TM[t, 9, 1]
        c9_1 = TC[t, 9, 1]
        m9_2 = TM[t, 9, 2]
        c9_2 = TC[t, 9, 2]
        m9_3 = TM[t, 9, 3]
        c9_3 = TC[t, 9, 3]
        m10_0 = TM[t, 10, 0]
        c10_0 = TC[t, 10, 0]
        m10_1 = TM[t, 10, 1]
        c10_1 = TC[t, 10, 1]
        m10_2 = TM[t, 10, 2]
        c10_2 = TC[t, 10, 2]
        m10_3 = TM[t, 10, 3]
        c10_3 = TC[t, 10, 3]
        m11_0 = TM[t, 11, 0]
        c11_0 = TC[t, 11, 0]
        m11_1 = TM[t, 11, 1]
        c11_1 = TC[t, 11, 1]
        m11_2 = TM[t, 11, 2]
        c11_2 = TC[t, 11, 2]
        m11_3 = TM[t, 11, 3]
        c11_3 = TC[t, 11, 3]
        for b in range(np.uint64(s), np.uint64(e)):
            o = b * np.uint64(4)
            s0 = fx[o + np.uint64(4)]
            s1 = fx[o + np.uint64(5)]
            s2 = fx[o + np.uint64(6)]
            s3 = fx[o + np.uint64(7)]
            x = w1[o + np.uint64(0)]
            z = w2[o + np.uint64(0)]
            s0 = s0 + m0_0 * x
            s0 = s0 + c0_0 * z
            s1 = s1 + m0_1 * x
            s1 = s1 + c0_1 * z
            s2 = s2 + m0_2 * x
            s2 = s2 + c0_2 * z
            s3 = s3 + m0_3 * x
            s3 = s3 + c0_3 * z
            x = w1[o + np.uint64(1)]
            z = w2[o + np.uint64(1)]
            s0 = s0 + m1_0 * x
            s0 = s0 + c1_0 * z
            s1 = s1 + m1_1 * x
            s1 = s1 + c1_1 * z
            s2 = s2 + m1_2 * x
            s2 = s2 + c1_2 * z
            s3 = s3 + m1_3 * x
            s3 = s3 + c1_3 * z
            x = w1[o + np.uint64(2)]
            z = w2[o + np.uint64(2)]
            s0 = s0 + m2_0 * x
            s0 = s0 + c2_0 * z
            s1 = s1 + m2_1 * x
            s1 = s1 + c2_1 * z
            s2 = s2 + m2_2 * x
            s2 = s2 + c2_2 * z
            s3 = s3 + m2_3 * x
            s3 = s3 + c2_3 * z
            x = w1[o + np.uint64(3)]
            z = w2[o + np.uint64(3)]
            s0 = s0 + m3_0 * x
            s0 = s0 + c3_0 * z
            s1 = s1 + m3_1 * x
            s1 = s1 + c3_1 * z
            s2 = s2 + m3_2 * x
            s2 = s2 + c3_2 * z
            s3 = s3 + m3_3 * x
            s3 = s3 + c3_3 * z
            x = w1[o + np.uint64(4)]
            z = w2[o + np.uint64(4)]
            s0 = s0 + m4_0 * x
            s0 = s0 + c4_0 * z
            s1 = s1 + m4_1 * x
            s1 = s1 + c4_1 * z
            s2 = s2 + m4_2 * x
            s2 = s2 + c4_2 * z
            s3 = s3 + m4_3 * x
            s3 = s3 + c4_3 * z
            x = w1[o + np.uint64(5)]
            z = w2[o + np.uint64(5)]
            s0 = s0 + m5_0 * x
            s0 = s0 + c5_0 * z
            s1 = s1 + m5_1 * x
            s1 = s1 + c5_1 * z
            s2 = s2 + m5_2 * x
            s2 = s2 + c5_2 * z
            s3 = s3 + m5_3 * x
            s3 = s3 + c5_3 * z
            x = w1[o + np.uint64(6)]
            z = w2[o + np.uint64(6)]
            s0 = s0 + m6_0 * x
            s0 = s0 + c6_0 * z
            s1 = s1 + m6_1 * x
            s1 = s1 + c6_1 * z
            s2 = s2 + m6_2 * x
            s2 = s2 + c6_2 * z
            s3 = s3 + m6_3 * x
            s3 = s3 + c6_3 * z
            x = w1[o + np.uint64(7)]
            z = w2[o + np.uint64(7)]
            s0 = s0 + m7_0 * x
            s0 = s0 + c7_0 * z
            s1 = s1 + m7_1 * x
            s1 = s1 + c7_1 * z
            s2 = s2 + m7_2 * x
            s2 = s2 + c7_2 * z
            s3 = s3 + m7_3 * x
            s3 = s3 + c7_3 * z
            x = w1[o + np.uint64(8)]
            z = w2[o + np.uint64(8)]
            s0 = s0 + m8_0 * x
            s0 = s0 + c8_0 * z
            s1 = s1 + m8_1 * x
            s1 = s1 + c8_1 * z
            s2 = s2 + m8_2 * x
            s2 = s2 + c8_2 * z
            s3 = s3 + m8_3 * x
            s3 = s3 + c8_3 * z
            x = w1[o + np.uint64(9)]
            z = w2[o + np.uint64(9)]
            s0 = s0 + m9_0 * x
            s0 = s0 + c9_0 * z
            s1 = s1 + m9_1 * x
            s1 = s1 + c9_1 * z
            s2 = s2 + m9_2 * x
            s2 = s2 + c9_2 * z
            s3 = s3 + m9_3 * x
            s3 = s3 + c9_3 * z
            x = w1[o + np.uint64(10)]
            z = w2[o + np.uint64(10)]
            s0 = s0 + m10_0 * x
            s0 = s0 + c10_0 * z
            s1 = s1 + m10_1 * x
            s1 = s1 + c10_1 * z
            s2 = s2 + m10_2 * x
            s2 = s2 + c10_2 * z
            s3 = s3 + m10_3 * x
            s3 = s3 + c10_3 * z
            x = w1[o + np.uint64(11)]
            z = w2[o + np.uint64(11)]
            s0 = s0 + m11_0 * x
            s0 = s0 + c11_0 * z
            s1 = s1 + m11_1 * x
            s1 = s1 + c11_1 * z
            s2 = s2 + m11_2 * x
            s2 = s2 + c11_2 * z
            s3 = s3 + m11_3 * x
            s3 = s3 + c11_3 * z
            bs[o + np.uint64(4)] = s0
            bs[o + np.uint64(5)] = s1
            bs[o + np.uint64(6)] = s2
            bs[o + np.uint64(7)] = s3


@njit(cache=True, fastmath={"contract"}, inline="always")
def rhs_narrow(TM, TC, segs, w1, w2, fx, bs, lo, hi):  # pragma: no cover - numba
    """``bs = M w1 + C w2 + fx`` on the runs of ``segs`` with ``segs[:, 3] == 1`` (block-row columns 2..9).

    Generated straight-line code (4 independent row sums, coefficients of a run hoisted): with
    SLP vectorisation (see :func:`_slp_vectorize`) the 4 rows of a block become one SIMD lane each.
    """
    for sg in range(segs.shape[0]):
        if segs[sg, 3] != 1:
            continue
        s = max(segs[sg, 0], lo)
        e = min(segs[sg, 1], hi + 1)
        if s >= e:
            continue
        t = segs[sg, 2]
        m2_0 = TM[t, 2, 0]
        c2_0 = TC[t, 2, 0]
        m2_1 = TM[t, 2, 1]
        c2_1 = TC[t, 2, 1]
        m2_2 = TM[t, 2, 2]
        c2_2 = TC[t, 2, 2]
        m2_3 = TM[t, 2, 3]
        c2_3 = TC[t, 2, 3]
        m3_0 = TM[t, 3, 0]
        c3_0 = TC[t, 3, 0]
        m3_1 = TM[t, 3, 1]
        c3_1 = TC[t, 3, 1]
        m3_2 = TM[t, 3, 2]
        c3_2 = TC[t, 3, 2]
        m3_3 = TM[t, 3, 3]
        c3_3 = TC[t, 3, 3]
        m4_0 = TM[t, 4, 0]
        c4_0 = TC[t, 4, 0]
        m4_1 = TM[t, 4, 1]
        c4_1 = TC[t, 4, 1]
        m4_2 = TM[t, 4, 2]
        c4_2 = TC[t, 4, 2]
        m4_3 = TM[t, 4, 3]
        c4_3 = TC[t, 4, 3]
        m5_0 = TM[t, 5, 0]
        c5_0 = TC[t, 5, 0]
        m5_1 = TM[t, 5, 1]
        c5_1 = TC[t, 5, 1]
        m5_2 = TM[t, 5, 2]
        c5_2 = TC[t, 5, 2]
        m5_3 = TM[t, 5, 3]
        c5_3 = TC[t, 5, 3]
        m6_0 = TM[t, 6, 0]
        c6_0 = TC[t, 6, 0]
        m6_1 = TM[t, 6, 1]
        c6_1 = TC[t, 6, 1]
        m6_2 = TM[t, 6, 2]
        c6_2 = TC[t, 6, 2]
        m6_3 = TM[t, 6, 3]
        c6_3 = TC[t, 6, 3]
        m7_0 = TM[t, 7, 0]
        c7_0 = TC[t, 7, 0]
        m7_1 = TM[t, 7, 1]
        c7_1 = TC[t, 7, 1]
        m7_2 = TM[t, 7, 2]
        c7_2 = TC[t, 7, 2]
        m7_3 = TM[t, 7, 3]
        c7_3 = TC[t, 7, 3]
        m8_0 = TM[t, 8, 0]
        c8_0 = TC[t, 8, 0]
        m8_1 = TM[t, 8, 1]
        c8_1 = TC[t, 8, 1]
        m8_2 = TM[t, 8, 2]
        c8_2 = TC[t, 8, 2]
        m8_3 = TM[t, 8, 3]
        c8_3 = TC[t, 8, 3]
        m9_0 = TM[t, 9, 0]
        c9_0 = TC[t, 9, 0]
        m9_1 = TM[t, 9, 1]
        c9_1 = TC[t, 9, 1]
        m9_2 = TM[t, 9, 2]
        c9_2 = TC[t, 9, 2]
        m9_3 = TM[t, 9, 3]
        c9_3 = TC[t, 9, 3]
        for b in range(np.uint64(s), np.uint64(e)):
            o = b * np.uint64(4)
            s0 = fx[o + np.uint64(4)]
            s1 = fx[o + np.uint64(5)]
            s2 = fx[o + np.uint64(6)]
            s3 = fx[o + np.uint64(7)]
            x = w1[o + np.uint64(2)]
            z = w2[o + np.uint64(2)]
            s0 = s0 + m2_0 * x
            s0 = s0 + c2_0 * z
            s1 = s1 + m2_1 * x
            s1 = s1 + c2_1 * z
            s2 = s2 + m2_2 * x
            s2 = s2 + c2_2 * z
            s3 = s3 + m2_3 * x
            s3 = s3 + c2_3 * z
            x = w1[o + np.uint64(3)]
            z = w2[o + np.uint64(3)]
            s0 = s0 + m3_0 * x
            s0 = s0 + c3_0 * z
            s1 = s1 + m3_1 * x
            s1 = s1 + c3_1 * z
            s2 = s2 + m3_2 * x
            s2 = s2 + c3_2 * z
            s3 = s3 + m3_3 * x
            s3 = s3 + c3_3 * z
            x = w1[o + np.uint64(4)]
            z = w2[o + np.uint64(4)]
            s0 = s0 + m4_0 * x
            s0 = s0 + c4_0 * z
            s1 = s1 + m4_1 * x
            s1 = s1 + c4_1 * z
            s2 = s2 + m4_2 * x
            s2 = s2 + c4_2 * z
            s3 = s3 + m4_3 * x
            s3 = s3 + c4_3 * z
            x = w1[o + np.uint64(5)]
            z = w2[o + np.uint64(5)]
            s0 = s0 + m5_0 * x
            s0 = s0 + c5_0 * z
            s1 = s1 + m5_1 * x
            s1 = s1 + c5_1 * z
            s2 = s2 + m5_2 * x
            s2 = s2 + c5_2 * z
            s3 = s3 + m5_3 * x
            s3 = s3 + c5_3 * z
            x = w1[o + np.uint64(6)]
            z = w2[o + np.uint64(6)]
            s0 = s0 + m6_0 * x
            s0 = s0 + c6_0 * z
            s1 = s1 + m6_1 * x
            s1 = s1 + c6_1 * z
            s2 = s2 + m6_2 * x
            s2 = s2 + c6_2 * z
            s3 = s3 + m6_3 * x
            s3 = s3 + c6_3 * z
            x = w1[o + np.uint64(7)]
            z = w2[o + np.uint64(7)]
            s0 = s0 + m7_0 * x
            s0 = s0 + c7_0 * z
            s1 = s1 + m7_1 * x
            s1 = s1 + c7_1 * z
            s2 = s2 + m7_2 * x
            s2 = s2 + c7_2 * z
            s3 = s3 + m7_3 * x
            s3 = s3 + c7_3 * z
            x = w1[o + np.uint64(8)]
            z = w2[o + np.uint64(8)]
            s0 = s0 + m8_0 * x
            s0 = s0 + c8_0 * z
            s1 = s1 + m8_1 * x
            s1 = s1 + c8_1 * z
            s2 = s2 + m8_2 * x
            s2 = s2 + c8_2 * z
            s3 = s3 + m8_3 * x
            s3 = s3 + c8_3 * z
            x = w1[o + np.uint64(9)]
            z = w2[o + np.uint64(9)]
            s0 = s0 + m9_0 * x
            s0 = s0 + c9_0 * z
            s1 = s1 + m9_1 * x
            s1 = s1 + c9_1 * z
            s2 = s2 + m9_2 * x
            s2 = s2 + c9_2 * z
            s3 = s3 + m9_3 * x
            s3 = s3 + c9_3 * z
            bs[o + np.uint64(4)] = s0
            bs[o + np.uint64(5)] = s1
            bs[o + np.uint64(6)] = s2
            bs[o + np.uint64(7)] = s3


def forward_arrays(FD: np.ndarray) -> np.ndarray:
    """FW (nb, 2, 4, 4): ``FW[b, 0, j, :]`` = column j of Dinv_b, ``FW[b, 1, j, :]`` = column j of E_b.

    Column storage lets the forward sweep form ``Dinv_b src_b`` and ``E_b y_{b−1}`` as sums of
    contiguous 4-vectors times scalars (SIMD lanes = the 4 rows of a block)."""
    return np.ascontiguousarray(np.transpose(FD[:, 0:2], (0, 1, 3, 2)))


@njit(cache=True, fastmath={"contract"}, inline="always")
def sweep_forward(FW, narrow, src, y, lo, hi, cont):  # pragma: no cover - numba
    """Forward sweep ``y_b = Dinv_b src_b − E_b y_{b−1}`` on blocks lo..hi (ghost-padded vectors).

    ``cont``: continue from the stored ``y_{lo−1}`` (else it is zero). Blocks with
    ``narrow[b] & 1`` have E_b[:, 0:2] = 0 exactly (two embankment rail nodes): those terms are
    skipped, which leaves every sum bit for bit unchanged. ``src`` may be ``y``. Unsigned indices
    (no negative-index handling) and the column storage of :func:`forward_arrays` let LLVM form
    ``Dinv_b src_b`` as 4-lane SIMD off the recurrence's critical path.
    """
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    p3 = 0.0
    if cont:
        p0 = y[4 * lo]
        p1 = y[4 * lo + 1]
        p2 = y[4 * lo + 2]
        p3 = y[4 * lo + 3]
    for b in range(lo, hi + 1):
        ub = np.uint64(b)
        o = ub * _U4 + _U4
        x0 = src[o]
        x1 = src[o + _U1]
        x2 = src[o + _U2]
        x3 = src[o + _U3]
        c0 = FW[ub, 0, 0, 0] * x0 + FW[ub, 0, 1, 0] * x1 + FW[ub, 0, 2, 0] * x2 + FW[ub, 0, 3, 0] * x3
        c1 = FW[ub, 0, 0, 1] * x0 + FW[ub, 0, 1, 1] * x1 + FW[ub, 0, 2, 1] * x2 + FW[ub, 0, 3, 1] * x3
        c2 = FW[ub, 0, 0, 2] * x0 + FW[ub, 0, 1, 2] * x1 + FW[ub, 0, 2, 2] * x2 + FW[ub, 0, 3, 2] * x3
        c3 = FW[ub, 0, 0, 3] * x0 + FW[ub, 0, 1, 3] * x1 + FW[ub, 0, 2, 3] * x2 + FW[ub, 0, 3, 3] * x3
        if narrow[ub] & 1:
            q0 = (c0 - FW[ub, 1, 2, 0] * p2) - FW[ub, 1, 3, 0] * p3
            q1 = (c1 - FW[ub, 1, 2, 1] * p2) - FW[ub, 1, 3, 1] * p3
            q2 = (c2 - FW[ub, 1, 2, 2] * p2) - FW[ub, 1, 3, 2] * p3
            q3 = (c3 - FW[ub, 1, 2, 3] * p2) - FW[ub, 1, 3, 3] * p3
        else:
            q0 = ((c0 - FW[ub, 1, 0, 0] * p0) - FW[ub, 1, 1, 0] * p1) - (
                FW[ub, 1, 2, 0] * p2 + FW[ub, 1, 3, 0] * p3
            )
            q1 = ((c1 - FW[ub, 1, 0, 1] * p0) - FW[ub, 1, 1, 1] * p1) - (
                FW[ub, 1, 2, 1] * p2 + FW[ub, 1, 3, 1] * p3
            )
            q2 = ((c2 - FW[ub, 1, 0, 2] * p0) - FW[ub, 1, 1, 2] * p1) - (
                FW[ub, 1, 2, 2] * p2 + FW[ub, 1, 3, 2] * p3
            )
            q3 = ((c3 - FW[ub, 1, 0, 3] * p0) - FW[ub, 1, 1, 3] * p1) - (
                FW[ub, 1, 2, 3] * p2 + FW[ub, 1, 3, 3] * p3
            )
        y[o] = q0
        y[o + _U1] = q1
        y[o + _U2] = q2
        y[o + _U3] = q3
        p0 = q0
        p1 = q1
        p2 = q2
        p3 = q3


@njit(cache=True, fastmath={"contract"}, inline="always")
def sweep_backward(FD, narrow, y, x, lo, hi):  # pragma: no cover - numba
    """Backward sweep ``x_b = Dinv_bᵀ y_b − F_b x_{b+1}`` from block hi down to lo (x_{hi+1} = 0).

    Blocks with ``narrow[b] & 2`` have F_b[:, 2:4] = 0 exactly (skipped, bit for bit the same sums).
    ``x`` may be ``y``; only blocks lo..hi of ``x`` are written.
    """
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    p3 = 0.0
    for k in range(hi - lo + 1):
        b = np.uint64(hi - k)  # unsigned: no negative-index handling
        o = b * _U4 + _U4
        y0 = y[o]
        y1 = y[o + _U1]
        y2 = y[o + _U2]
        y3 = y[o + _U3]
        c0 = FD[b, 0, 0, 0] * y0 + FD[b, 0, 1, 0] * y1 + FD[b, 0, 2, 0] * y2 + FD[b, 0, 3, 0] * y3
        c1 = FD[b, 0, 1, 1] * y1 + FD[b, 0, 2, 1] * y2 + FD[b, 0, 3, 1] * y3
        c2 = FD[b, 0, 2, 2] * y2 + FD[b, 0, 3, 2] * y3
        c3 = FD[b, 0, 3, 3] * y3
        if narrow[b] & 2:
            q0 = (c0 - FD[b, 2, 0, 0] * p0) - FD[b, 2, 0, 1] * p1
            q1 = (c1 - FD[b, 2, 1, 0] * p0) - FD[b, 2, 1, 1] * p1
            q2 = (c2 - FD[b, 2, 2, 0] * p0) - FD[b, 2, 2, 1] * p1
            q3 = (c3 - FD[b, 2, 3, 0] * p0) - FD[b, 2, 3, 1] * p1
        else:
            q0 = ((c0 - FD[b, 2, 0, 0] * p0) - FD[b, 2, 0, 1] * p1) - (
                FD[b, 2, 0, 2] * p2 + FD[b, 2, 0, 3] * p3
            )
            q1 = ((c1 - FD[b, 2, 1, 0] * p0) - FD[b, 2, 1, 1] * p1) - (
                FD[b, 2, 1, 2] * p2 + FD[b, 2, 1, 3] * p3
            )
            q2 = ((c2 - FD[b, 2, 2, 0] * p0) - FD[b, 2, 2, 1] * p1) - (
                FD[b, 2, 2, 2] * p2 + FD[b, 2, 2, 3] * p3
            )
            q3 = ((c3 - FD[b, 2, 3, 0] * p0) - FD[b, 2, 3, 1] * p1) - (
                FD[b, 2, 3, 2] * p2 + FD[b, 2, 3, 3] * p3
            )
        x[o] = q0
        x[o + _U1] = q1
        x[o + _U2] = q2
        x[o + _U3] = q3
        p0 = q0
        p1 = q1
        p2 = q2
        p3 = q3


@njit(cache=True, fastmath={"contract"}, inline="always")
def sweep_backward_update(FD, narrow, y, u, v, a, w1, w2, coef, lo, hi):  # pragma: no cover - numba
    """:func:`sweep_backward` of ``y`` fused with the Newmark update of (u, v, a) and the next
    step's ``w1 = a0 u + a2 v + a3 a``, ``w2 = a1 u + a4 v + a5 a`` of each block."""
    a0, a1, a2, a3, a4, a5, a6, a7 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5], coef[6], coef[7]
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    p3 = 0.0
    for k in range(hi - lo + 1):
        b = np.uint64(hi - k)  # unsigned: no negative-index handling
        o = b * _U4 + _U4
        y0 = y[o]
        y1 = y[o + _U1]
        y2 = y[o + _U2]
        y3 = y[o + _U3]
        c0 = FD[b, 0, 0, 0] * y0 + FD[b, 0, 1, 0] * y1 + FD[b, 0, 2, 0] * y2 + FD[b, 0, 3, 0] * y3
        c1 = FD[b, 0, 1, 1] * y1 + FD[b, 0, 2, 1] * y2 + FD[b, 0, 3, 1] * y3
        c2 = FD[b, 0, 2, 2] * y2 + FD[b, 0, 3, 2] * y3
        c3 = FD[b, 0, 3, 3] * y3
        if narrow[b] & 2:
            q0 = (c0 - FD[b, 2, 0, 0] * p0) - FD[b, 2, 0, 1] * p1
            q1 = (c1 - FD[b, 2, 1, 0] * p0) - FD[b, 2, 1, 1] * p1
            q2 = (c2 - FD[b, 2, 2, 0] * p0) - FD[b, 2, 2, 1] * p1
            q3 = (c3 - FD[b, 2, 3, 0] * p0) - FD[b, 2, 3, 1] * p1
        else:
            q0 = ((c0 - FD[b, 2, 0, 0] * p0) - FD[b, 2, 0, 1] * p1) - (
                FD[b, 2, 0, 2] * p2 + FD[b, 2, 0, 3] * p3
            )
            q1 = ((c1 - FD[b, 2, 1, 0] * p0) - FD[b, 2, 1, 1] * p1) - (
                FD[b, 2, 1, 2] * p2 + FD[b, 2, 1, 3] * p3
            )
            q2 = ((c2 - FD[b, 2, 2, 0] * p0) - FD[b, 2, 2, 1] * p1) - (
                FD[b, 2, 2, 2] * p2 + FD[b, 2, 2, 3] * p3
            )
            q3 = ((c3 - FD[b, 2, 3, 0] * p0) - FD[b, 2, 3, 1] * p1) - (
                FD[b, 2, 3, 2] * p2 + FD[b, 2, 3, 3] * p3
            )
        p0 = q0
        p1 = q1
        p2 = q2
        p3 = q3
        an0 = a0 * (q0 - u[o]) - a2 * v[o] - a3 * a[o]
        an1 = a0 * (q1 - u[o + _U1]) - a2 * v[o + _U1] - a3 * a[o + _U1]
        an2 = a0 * (q2 - u[o + _U2]) - a2 * v[o + _U2] - a3 * a[o + _U2]
        an3 = a0 * (q3 - u[o + _U3]) - a2 * v[o + _U3] - a3 * a[o + _U3]
        vn0 = v[o] + a6 * a[o] + a7 * an0
        vn1 = v[o + _U1] + a6 * a[o + _U1] + a7 * an1
        vn2 = v[o + _U2] + a6 * a[o + _U2] + a7 * an2
        vn3 = v[o + _U3] + a6 * a[o + _U3] + a7 * an3
        u[o] = q0
        u[o + _U1] = q1
        u[o + _U2] = q2
        u[o + _U3] = q3
        v[o] = vn0
        v[o + _U1] = vn1
        v[o + _U2] = vn2
        v[o + _U3] = vn3
        a[o] = an0
        a[o + _U1] = an1
        a[o + _U2] = an2
        a[o + _U3] = an3
        w1[o] = a0 * q0 + a2 * vn0 + a3 * an0
        w1[o + _U1] = a0 * q1 + a2 * vn1 + a3 * an1
        w1[o + _U2] = a0 * q2 + a2 * vn2 + a3 * an2
        w1[o + _U3] = a0 * q3 + a2 * vn3 + a3 * an3
        w2[o] = a1 * q0 + a4 * vn0 + a5 * an0
        w2[o + _U1] = a1 * q1 + a4 * vn1 + a5 * an1
        w2[o + _U2] = a1 * q2 + a4 * vn2 + a5 * an2
        w2[o + _U3] = a1 * q3 + a4 * vn3 + a5 * an3


@contextmanager
def _slp_vectorize():
    """Compile the kernels called inside with LLVM's SLP vectoriser on (numba's default is off).

    The generated straight-line block code (:func:`rhs_full`, :func:`rhs_narrow`) then runs as
    4-lane SIMD. SLP vectorisation does not reassociate floating-point operations. Only
    compilation reads the flag: later calls (or calls served from numba's on-disk cache) just
    toggle it. The kernels called by :func:`passage_kernel` are inlined at numba level
    (``inline="always"``): as separate functions, a freshly compiled kernel and the same kernel
    loaded from the on-disk cache differed in the last bits with SLP on (the JIT process calls the
    callees' own copies, the cached object its re-optimised inlined copies), which would break
    bit-for-bit reproducibility across processes (e.g. SubprocVecEnv workers vs the parent).
    """
    old = numba.config.SLP_VECTORIZE
    numba.config.SLP_VECTORIZE = 1
    try:
        yield
    finally:
        numba.config.SLP_VECTORIZE = old


@njit(cache=True, fastmath={"contract"})
def passage_kernel(
    FD,
    FW,
    narrow,
    TM,
    TC,
    segs,
    rail_pos,
    x_nodes,
    node_block,
    Ginv,
    VmT,
    VcT,
    AvT,
    qv,
    c_veh,
    c_dof,
    Hc,
    body_local,
    cidx,
    pres,
    uws,
    kH,
    contact_loss,
    x0w,
    speed,
    dt,
    n_steps,
    rr,
    coef,
    u,
    v,
    a,
    uv,
    vv,
    av,
    Fall,
    active,
    mid_b,
    mid_r,
    rec_every,
    win_margin,
    bridge_len,
    o_bd,
    o_ba,
    o_ra,
    o_rel,
    o_cb,
    o_F,
    o_sep,
    limit_u,
    limit_F,
):  # pragma: no cover - numba
    """Run the passage; state arrays are updated in place. Returns (status, step).

    Structure state u, v, a: ghost-padded block layout (block b at 4(b+1)); ``FD[b] = [Dinv_b, E_b,
    F_b]`` of the factorised A; M and C block rows by type (``TM[btype[b]]``). Train state
    (n_vehicles, n_dof_vehicle). Only blocks within ``win_margin`` [m] of the bridge or of a wheelset
    are integrated (``win_margin < 0``: all blocks); the line beyond is at rest to rounding.
    status 0: done; 1: diverged at ``step``; 2: contact problem failed at ``step``.
    """
    a0, a1, a2, a3, a4, a5, a6, a7 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5], coef[6], coef[7]
    ns = u.shape[0]
    nveh = uv.shape[0]
    nd = uv.shape[1]
    nw = x0w.shape[0]
    nc = c_veh.shape[0]
    nn = x_nodes.shape[0]
    nb = FD.shape[0]
    n_spans = mid_b.shape[0]
    gw = (Ginv.shape[1] - 1 - 2 * G_PAD) // 2
    w1 = np.zeros(ns)
    w2 = np.zeros(ns)
    bs = np.zeros(ns)
    un = np.zeros(ns)
    u0 = np.zeros(ns)
    fx = np.zeros(ns)
    wv_hi = -1
    w1v = np.empty(nd)
    w2v = np.empty(nd)
    v0 = np.zeros((nveh, nd))
    g0 = np.empty(nc)
    Fc = np.zeros(nc)
    W = np.empty((nc, nc))
    Gb = np.zeros((nc, nc, 4, 4))
    near = np.zeros((nc, nc), dtype=np.bool_)
    idx_w = np.empty(nc, dtype=np.int64)  # work arrays of the contact solve
    L_w = np.empty((nc, nc))
    y_w = np.empty(nc)
    r_w = np.empty(nc)
    d_w = np.empty(nc)
    ew = np.zeros(nw, dtype=np.int64)
    eprev = np.full(nw, -2, dtype=np.int64)
    Nw = np.zeros((nw, 4))
    onr = np.zeros(nw, dtype=np.bool_)
    chg = np.zeros(nw, dtype=np.bool_)
    wheel_of_c = np.empty(nc, dtype=np.int64)
    for j in range(nw):
        if cidx[j] >= 0:
            wheel_of_c[cidx[j]] = j
    xlo = x_nodes[0]
    xhi = x_nodes[nn - 1]
    xmin0 = x0w[0]
    xmax0 = x0w[0]
    for j in range(nw):
        xmin0 = min(xmin0, x0w[j])
        xmax0 = max(xmax0, x0w[j])
    for j in range(nw):  # initial element of each wheel
        e = 0
        while e < nn - 2 and x0w[j] > x_nodes[e + 1]:
            e += 1
        ew[j] = e
    nhi = 0
    blo = 0
    bhi = nb - 1
    rec = 0
    for step in range(0, n_steps + 1):
        t = step * dt
        # ---- integration window (blocks) ----
        if win_margin >= 0.0:
            # Only the front end of the window moves: the solve on blocks 0..bhi with zero beyond is
            # exactly Newmark on the leading sub-system (whose factor is the leading part of the full
            # factor), so the truncation is consistent and stable.
            xb = max(xmax0 + speed * t, bridge_len) + win_margin
            while nhi < nn - 1 and x_nodes[nhi] < xb:
                nhi += 1
            bhi = node_block[nhi]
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
                code = e if onr[j] else -1
                chg[j] = code != eprev[j]
                eprev[j] = code
        if step > 0:
            # ---- 1. effective loads (+ forward sweep of the contact-free solve) ----
            wtop = min(bhi + 1, nb - 1)
            while wv_hi < wtop:  # blocks entering the window: w from their (frozen) state
                wv_hi += 1
                for i in range(4 * wv_hi + 4, 4 * wv_hi + 8):
                    w1[i] = a0 * u[i] + a2 * v[i] + a3 * a[i]
                    w2[i] = a1 * u[i] + a4 * v[i] + a5 * a[i]
            for j in range(nw):
                if cidx[j] < 0 and onr[j]:
                    for p in range(4):
                        fx[rail_pos[2 * ew[j] + p]] -= pres[j] * Nw[j, p]
            rhs_full(TM, TC, segs, w1, w2, fx, bs, blo, bhi)
            rhs_narrow(TM, TC, segs, w1, w2, fx, bs, blo, bhi)
            sweep_forward(FW, narrow, bs, un, blo, bhi, False)
            for j in range(nw):
                if cidx[j] < 0 and onr[j]:
                    for p in range(4):
                        fx[rail_pos[2 * ew[j] + p]] = 0.0
            # train: contact-free response v0 = A_v⁻¹(g + M_v w1 + C_v w2) = q + (A_v⁻¹M_v) w1 + (A_v⁻¹C_v) w2
            for k in range(nveh):
                for m in range(nd):
                    w1v[m] = a0 * uv[k, m] + a2 * vv[k, m] + a3 * av[k, m]
                    w2v[m] = a1 * uv[k, m] + a4 * vv[k, m] + a5 * av[k, m]
                for i in range(nd):
                    v0[k, i] = qv[k, i]
                for m in range(nd):
                    x1 = w1v[m]
                    x2 = w2v[m]
                    for i in range(nd):
                        v0[k, i] += VmT[k, m, i] * x1 + VcT[k, m, i] * x2
            # ---- 2. contact-free structure response, only where the contact problem reads it ----
            # (blocks from the rearmost wheel in contact up: the backward sweep from bhi down to
            # there gives exactly the values of the full solve)
            rear = bhi + 1
            for j in range(nw):
                if cidx[j] >= 0 and onr[j]:
                    rear = min(rear, node_block[ew[j]])
            if rear <= bhi:
                sweep_backward(FD, narrow, un, u0, rear, bhi)
            # ---- 3. contact problem ----
            for c in range(nc):
                j = wheel_of_c[c]
                s = rr[step, j] - v0[c_veh[c], c_dof[c]] - uws[c]
                if onr[j]:
                    b0 = 2 * ew[j]
                    for p in range(4):
                        s += Nw[j, p] * u0[rail_pos[b0 + p]]
                g0[c] = s
            # (unsigned indices below: no negative-index handling in this 210-pair loop)
            for c_ in range(nc):
                c = np.uint64(c_)
                j = np.uint64(wheel_of_c[c])
                onj = onr[j]
                chj = chg[j]
                bj = 2 * ew[j]
                n0 = Nw[j, 0]
                n1 = Nw[j, 1]
                n2 = Nw[j, 2]
                n3 = Nw[j, 3]
                for d_ in range(c_, nc):
                    d = np.uint64(d_)
                    jj = np.uint64(wheel_of_c[d])
                    s = Hc[c, d]
                    if onj and onr[jj]:
                        bk = 2 * ew[jj]
                        if chj or chg[jj]:
                            # the pair's 4 × 4 block G[bj + p, bk + q]; beyond the band it is zero.
                            # Read from the rows of the wheel that stayed in its element (G is
                            # symmetric): those rows are in cache from earlier steps, the new
                            # element's rows of the 6 MB table mostly are not.
                            near[c, d] = abs(bk - bj) <= gw + G_PAD - 3
                            if near[c, d]:
                                if chg[jj] and not chj:
                                    for p in range(4):
                                        r_ = np.uint64(bj + p)
                                        col = np.uint64(bk - bj - p + gw + G_PAD)
                                        Gb[c, d, p, 0] = Ginv[r_, col]
                                        Gb[c, d, p, 1] = Ginv[r_, col + _U1]
                                        Gb[c, d, p, 2] = Ginv[r_, col + _U2]
                                        Gb[c, d, p, 3] = Ginv[r_, col + _U3]
                                else:
                                    for q in range(4):
                                        r_ = np.uint64(bk + q)
                                        col = np.uint64(bj - bk - q + gw + G_PAD)
                                        Gb[c, d, 0, q] = Ginv[r_, col]
                                        Gb[c, d, 1, q] = Ginv[r_, col + _U1]
                                        Gb[c, d, 2, q] = Ginv[r_, col + _U2]
                                        Gb[c, d, 3, q] = Ginv[r_, col + _U3]
                        if near[c, d]:
                            t0 = n0 * Gb[c, d, 0, 0] + n1 * Gb[c, d, 1, 0] + n2 * Gb[c, d, 2, 0] + n3 * Gb[c, d, 3, 0]
                            t1 = n0 * Gb[c, d, 0, 1] + n1 * Gb[c, d, 1, 1] + n2 * Gb[c, d, 2, 1] + n3 * Gb[c, d, 3, 1]
                            t2 = n0 * Gb[c, d, 0, 2] + n1 * Gb[c, d, 1, 2] + n2 * Gb[c, d, 2, 2] + n3 * Gb[c, d, 3, 2]
                            t3 = n0 * Gb[c, d, 0, 3] + n1 * Gb[c, d, 1, 3] + n2 * Gb[c, d, 2, 3] + n3 * Gb[c, d, 3, 3]
                            s += (t0 * Nw[jj, 0] + t1 * Nw[jj, 1]) + (t2 * Nw[jj, 2] + t3 * Nw[jj, 3])
                    W[c, d] = s
                    W[d, c] = s
                W[c, c] += 1.0 / kH
            if nc > 0:
                it = solve_contact(W, g0, active, contact_loss, Fc, idx_w, L_w, y_w, r_w, d_w)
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
                        bs[rail_pos[b0 + p]] -= f * Nw[j, p]
            # u = A⁻¹(b − Nᵀ F): the forward sweep of b − Nᵀ F equals that of b (kept in un) before
            # the rearmost contact block, so it restarts there; then the backward sweep and update.
            if rear <= bhi:
                sweep_forward(FW, narrow, bs, un, rear, bhi, True)
            sweep_backward_update(FD, narrow, un, u, v, a, w1, w2, coef, blo, bhi)
            for c in range(nc):
                k = c_veh[c]
                for i in range(nd):
                    v0[k, i] += AvT[k, c_dof[c], i] * Fc[c]
            for k in range(nveh):
                for i in range(nd):
                    s = v0[k, i]
                    an = a0 * (s - uv[k, i]) - a2 * vv[k, i] - a3 * av[k, i]
                    vv[k, i] = vv[k, i] + a6 * av[k, i] + a7 * an
                    av[k, i] = an
                    uv[k, i] = s
            # ---- divergence check ----
            bad = False
            for j in range(nw):
                if not abs(Fall[j]) < limit_F:
                    bad = True
            for k in range(nveh):
                for i in range(nd):
                    if not abs(uv[k, i]) < limit_u:
                        bad = True
            for s_ in range(n_spans):
                if not abs(u[mid_b[s_]]) < limit_u:
                    bad = True
            if step % 32 == 0:
                for i in range(4 * blo + 4, 4 * bhi + 8):
                    if not abs(u[i]) < limit_u:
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
            for k in range(nveh):
                o_cb[rec, k] = av[k, body_local] if body_local >= 0 else 0.0
            for j in range(nw):
                o_F[rec, j] = Fall[j]
                c = cidx[j]
                if c >= 0:
                    yr = 0.0
                    if onr[j]:
                        b0 = 2 * ew[j]
                        for p in range(4):
                            yr += Nw[j, p] * u[rail_pos[b0 + p]]
                    o_sep[rec, j] = uv[c_veh[c], c_dof[c]] + uws[c] - yr - rr[step, j]
                else:
                    o_sep[rec, j] = 0.0
            rec += 1
    return 0, n_steps


# --------------------------------------------------------------------------------------------------
# orchestration


@dataclass(frozen=True, kw_only=True)
class StaticModel:
    """Model-only data: structure, train, block layout and matrices, stiffness factor for statics."""

    model: ModelConfig
    structure: Structure
    train: TrainMatrices
    layout: BlockLayout
    MD: np.ndarray
    ML: np.ndarray
    CD: np.ndarray
    CL: np.ndarray
    KD: np.ndarray
    KL: np.ndarray
    K_Dinv: np.ndarray
    K_B: np.ndarray
    rail_pos: np.ndarray  # (2·n_nodes,) padded index of [w0, θ0, w1, θ1, ...]
    veh_nd: int  # DOFs per vehicle
    Mv: np.ndarray  # (n_veh, nd, nd)
    Cv: np.ndarray
    Kv: np.ndarray
    gv: np.ndarray  # (n_veh, nd)
    c_veh: np.ndarray  # (n_c,) vehicle of each contact wheelset
    c_dof: np.ndarray  # (n_c,) local DOF of each contact wheelset
    body_local: int
    TM: np.ndarray  # (n_types, 12, 4) unique transposed block rows of M
    TC: np.ndarray  # (n_types, 12, 4) of C
    btype: np.ndarray  # (n_blocks,) block-row type
    segs: np.ndarray  # (n_runs, 4) runs (first block, end block, type, narrow) of equal block-row type


@dataclass(frozen=True, kw_only=True)
class Assembled:
    """Everything that depends only on (model, dt): matrices, factors, compliances."""

    model: ModelConfig
    dt: float
    sm: StaticModel
    coef: np.ndarray  # (8,) Newmark a0..a7
    Dinv: np.ndarray  # block Cholesky of A = K + a0 M + a1 C
    B: np.ndarray
    Ginv: np.ndarray  # (n_rail_dof, 2w+1+2·G_PAD) band of the block of A⁻¹ on the rail DOFs (zero-padded)
    Avinv: np.ndarray  # (n_veh, nd, nd) inverse of each vehicle's effective matrix
    VmT: np.ndarray  # (n_veh, nd, nd) (A_v⁻¹ M_v)ᵀ of each vehicle
    VcT: np.ndarray  # (n_veh, nd, nd) (A_v⁻¹ C_v)ᵀ of each vehicle
    Hc: np.ndarray  # (n_c, n_c) train compliance at the contact wheelsets
    FD: np.ndarray  # (n_blocks, 3, 4, 4) factor arrays [Dinv_b, E_b, F_b] of the sweeps
    narrow: np.ndarray  # (n_blocks,) int64: bit 0 E_b[:, :2] = 0, bit 1 F_b[:, 2:] = 0 (exact zeros)
    FW: np.ndarray  # (n_blocks, 2, 4, 4) columns of Dinv_b and E_b for the forward sweep

    @property
    def structure(self) -> Structure:
        return self.sm.structure

    @property
    def train(self) -> TrainMatrices:
        return self.sm.train


_STATIC_CACHE: OrderedDict = OrderedDict()
_DYN_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 8


def _cached(cache: OrderedDict, key, build):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    val = build()
    cache[key] = val
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return val


def clear_caches() -> None:
    """Forget all cached assembled models and factorisations."""
    _STATIC_CACHE.clear()
    _DYN_CACHE.clear()


def static_model(model: ModelConfig) -> StaticModel:
    """Assembled structure and train of ``model`` in the block layout (cached on the model)."""

    def build() -> StaticModel:
        st = assemble(model)
        tr = train_matrices(model.train, model.solver.gravity)
        lay = block_layout(st)
        MD, ML = to_blocks(st.M, lay)
        CD, CL = to_blocks(st.C, lay)
        KD, KL = to_blocks(st.K, lay)
        Kd_pad, _ = to_blocks(st.K, lay, pad_diag=1.0)
        K_Dinv, K_B, status = block_cholesky(Kd_pad, KL)
        if status:
            raise ValueError(
                f"model {model.name!r}: the structure stiffness is singular near block {status - 1} "
                "(check the supports and the rail bed)"
            )
        nveh = model.train.n_vehicles
        nd = model.train.vehicle.n_dof
        Mv = np.zeros((nveh, nd, nd))
        Cv = np.zeros((nveh, nd, nd))
        Kv = np.zeros((nveh, nd, nd))
        gv = np.zeros((nveh, nd))
        for k in range(nveh):
            sl = slice(k * nd, (k + 1) * nd)
            Mv[k], Cv[k], Kv[k], gv[k] = tr.M[sl, sl], tr.C[sl, sl], tr.K[sl, sl], tr.gravity[sl]
        c_veh = (tr.wheel_dof // nd).astype(np.int64) if nd else np.zeros(0, dtype=np.int64)
        c_dof = (tr.wheel_dof % nd).astype(np.int64) if nd else np.zeros(0, dtype=np.int64)
        body_local = int(tr.body_dof[0] % nd) if nd and tr.body_dof[0] >= 0 else -1
        TM, TC, btype = block_types(row_blocks(MD, ML), row_blocks(CD, CL))
        cut = np.flatnonzero(np.diff(btype)) + 1
        seg_start = np.concatenate([[0], cut])
        seg_end = np.concatenate([cut, [len(btype)]])
        edge = [0, 1, 10, 11]  # block-row columns of the outer nodes of blocks b−1 and b+1
        kind = np.array([int(not (np.any(TM[t][edge]) or np.any(TC[t][edge]))) for t in btype[seg_start]])
        segs = np.stack([seg_start, seg_end, btype[seg_start], kind], axis=1).astype(np.int64)
        return StaticModel(
            TM=TM,
            TC=TC,
            btype=btype,
            segs=segs,
            model=model,
            structure=st,
            train=tr,
            layout=lay,
            MD=MD,
            ML=ML,
            CD=CD,
            CL=CL,
            KD=KD,
            KL=KL,
            K_Dinv=K_Dinv,
            K_B=K_B,
            rail_pos=lay.pos[st.rail_dof_flat],
            veh_nd=nd,
            Mv=Mv,
            Cv=Cv,
            Kv=Kv,
            gv=gv,
            c_veh=c_veh,
            c_dof=c_dof,
            body_local=body_local,
        )

    return _cached(_STATIC_CACHE, model, build)


def assembled(model: ModelConfig, dt: float) -> Assembled:
    """Factorised effective matrices of ``model`` at step ``dt`` (cached on (model, dt))."""

    def build() -> Assembled:
        sm = static_model(model)
        co = np.array(NewmarkCoefficients(dt=dt).a)
        a0, a1 = co[0], co[1]
        AD = sm.KD + a0 * sm.MD + a1 * sm.CD
        AL = sm.KL + a0 * sm.ML + a1 * sm.CL
        pad = np.flatnonzero(sm.layout.pad)
        AD[pad // BS, pad % BS, pad % BS] = 1.0
        Dinv, B, status = block_cholesky(AD, AL)
        if status:
            raise ValueError(
                f"model {model.name!r}: effective matrix not positive definite near block {status - 1}"
            )
        Gfull = np.empty((len(sm.rail_pos), len(sm.rail_pos)))
        _rail_inverse_block_kernel(Dinv, B, sm.rail_pos, Gfull)
        Ginv = _band(Gfull, model)
        del Gfull
        Av = sm.Kv + a0 * sm.Mv + a1 * sm.Cv
        Avinv = np.linalg.inv(Av) if sm.veh_nd else np.zeros_like(Av)
        nc = len(sm.c_veh)
        FD = fast_factor_arrays(Dinv, B)
        Hc = np.zeros((nc, nc))
        for c in range(nc):
            for d in range(nc):
                if sm.c_veh[c] == sm.c_veh[d]:
                    Hc[c, d] = Avinv[sm.c_veh[c], sm.c_dof[c], sm.c_dof[d]]
        return Assembled(
            model=model,
            dt=dt,
            sm=sm,
            coef=co,
            Dinv=Dinv,
            B=B,
            Ginv=Ginv,
            Avinv=np.ascontiguousarray(Avinv),
            VmT=np.ascontiguousarray(np.transpose(Avinv @ sm.Mv, (0, 2, 1))),
            VcT=np.ascontiguousarray(np.transpose(Avinv @ sm.Cv, (0, 2, 1))),
            Hc=Hc,
            FD=FD,
            narrow=_narrow_flags(FD),
            FW=forward_arrays(FD),
        )

    return _cached(_DYN_CACHE, (model, float(dt)), build)


def _narrow_flags(FD: np.ndarray) -> np.ndarray:
    """Per block: 1 if E_b[:, 0:2] == 0 and 2 if F_b[:, 2:4] == 0 exactly (two embankment rail nodes)."""
    e = ~np.any(FD[:, 1, :, 0:2], axis=(1, 2))
    f = ~np.any(FD[:, 2, :, 2:4], axis=(1, 2))
    return (e.astype(np.int64) | (2 * f.astype(np.int64))).astype(np.int64)


G_PAD = 8  # zero columns on each side of the band storage of the rail compliance


def _band(G: np.ndarray, model: ModelConfig) -> np.ndarray:
    """Band storage ``Gb[r, c − r + w + G_PAD]`` of the rail compliance block, |c − r| ≤ w, with
    G_PAD zero columns on either side (the kernel reads a wheel pair's 4 × 4 block without bounds tests).

    w covers every pair of wheelsets of the train (all that the kernel reads) but stops where
    |G| has decayed below 1e-17 of the row maximum (the dynamic compliance is local at small dt).
    """
    n = G.shape[0]
    span = model.train_wheel_span
    dx_min = float(np.min(np.diff(static_model(model).structure.x_nodes)))
    w_max = min(n - 1, 2 * (int(math.ceil(span / dx_min)) + 2) + 4)
    amax = np.max(np.abs(G), axis=1)
    w = 4
    idx = np.arange(n)
    for d in range(w_max, 3, -1):
        vals = np.abs(G[idx[:-d], idx[d:]])
        if np.any(vals > 1e-17 * np.minimum(amax[:-d], amax[d:])):
            w = d
            break
    w = min(w_max, w + 4)
    out = np.zeros((n, 2 * w + 1 + 2 * G_PAD))
    for d in range(-w, w + 1):
        r = idx[max(0, -d) : n - max(0, d)]
        out[r, d + w + G_PAD] = G[r, r + d]
    return out


@njit(cache=True)
def _rail_inverse_block_kernel(Dinv, B, rpos, out):  # pragma: no cover - numba
    n = Dinv.shape[0] * 4
    nb = Dinv.shape[0]
    m = rpos.shape[0]
    y = np.empty(n)
    for c in range(m):
        for i in range(n):
            y[i] = 0.0
        y[rpos[c]] = 1.0
        block_solve(Dinv, B, y, 0, nb - 1)
        for r in range(m):
            out[r, c] = y[rpos[r]]


def static_equilibrium(sm: StaticModel, x_w: np.ndarray, r_w: np.ndarray) -> dict[str, np.ndarray]:
    """Static equilibrium of the train standing at wheel positions ``x_w`` on irregularity ``r_w``.

    Solves K_s u_s = −Nᵀ F, K_v u_v = g + Eᵀ F, F = k_H max(N u_s + r − E u_v, 0) (active set).
    Structure self-weight is not included: displacements are train-induced.

    Returns dict with u (padded structure state), uv (n_veh, nd), F (n_w,) [N], active (n_c,) bool.
    """
    st, tr = sm.structure, sm.train
    kH = sm.model.contact.hertz_stiffness
    e, N, on = st.rail_row(x_w)
    nw = len(x_w)
    npad = sm.layout.n_blocks * BS
    nb = sm.layout.n_blocks
    cols = np.zeros((nw, npad))
    for j in range(nw):
        if on[j]:
            cols[j, sm.rail_pos[2 * e[j] : 2 * e[j] + 4]] = N[j]
    Z = np.ascontiguousarray(cols.T)  # (npad, nw): column j = K_s⁻¹ N_jᵀ (zero for a wheel off the rail)
    block_solve_columns(sm.K_Dinv, sm.K_B, Z, 0, nb - 1)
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
    nveh = sm.model.train.n_vehicles
    return {"u": u, "uv": uv.reshape(nveh, sm.veh_nd), "F": Fall, "active": active}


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


def run_passage(
    asm: Assembled,
    *,
    speed: float,
    x0w: np.ndarray,
    n_steps: int,
    r: np.ndarray,
    contact_loss: bool,
    record_every: int = 1,
    window: bool = True,
) -> KernelOutput:
    """Integrate one passage with the fast kernel.

    Parameters
    ----------
    asm : assembled model at step dt; speed : train speed [m/s]; x0w : (n_w,) wheel positions at t=0 [m];
    n_steps : number of steps; r : (n_steps+1, n_w) irregularity under each wheel at each step [m];
    contact_loss : allow loss of contact; record_every : record every k-th step;
    window : integrate only the blocks within ``solver.window_margin`` of the bridge and the train.
    """
    sm = asm.sm
    st, tr = sm.structure, sm.train
    eq = static_equilibrium(sm, x0w, r[0])
    u = np.zeros(eq["u"].shape[0] + 2 * BS)  # ghost-padded: block b at 4(b+1)
    u[BS:-BS] = eq["u"]
    v = np.zeros_like(u)
    a = np.zeros_like(u)
    # The train is integrated relative to its static equilibrium uv_s (δ = uv − uv_s, gravity replaced by
    # g − K uv_s): this keeps the ~0.5 m static suspension sag out of the Newmark differences (rounding).
    uv_s = np.ascontiguousarray(eq["uv"])
    gv_rel = sm.gv - np.einsum("kij,kj->ki", sm.Kv, uv_s)
    uws = uv_s[sm.c_veh, sm.c_dof] if len(sm.c_veh) else np.zeros(0)
    uv = np.zeros_like(uv_s)
    vv = np.zeros_like(uv)
    av = np.zeros_like(uv)
    Fall = eq["F"].copy()
    active = eq["active"].copy() if contact_loss else np.ones(len(tr.wheel_dof), dtype=bool)
    n_rec = n_steps // record_every + 1
    nsp = len(st.mid_bridge_dof)
    nveh = asm.model.train.n_vehicles
    nw = len(x0w)
    out = {k: np.zeros((n_rec, nsp)) for k in ("bd", "ba", "ra", "rel")}
    o_cb = np.zeros((n_rec, nveh))
    o_F = np.zeros((n_rec, nw))
    o_sep = np.zeros((n_rec, nw))
    limit_F = LIMIT_F_FACTOR * max(1.0, float(np.max(np.abs(tr.static_wheel_loads))))
    pos = sm.layout.pos
    margin = float(asm.model.solver.window_margin) if window else -1.0
    kargs = (
        asm.FD,
        asm.FW,
        asm.narrow,
        sm.TM,
        sm.TC,
        sm.segs,
        sm.rail_pos + BS,
        st.x_nodes,
        sm.layout.node_block,
        asm.Ginv,
        asm.VmT,
        asm.VcT,
        np.ascontiguousarray(np.transpose(asm.Avinv, (0, 2, 1))),
        np.einsum("kij,kj->ki", asm.Avinv, gv_rel),
        sm.c_veh,
        sm.c_dof,
        asm.Hc,
        sm.body_local,
        tr.contact_index,
        tr.prescribed_force,
        uws,
        float(asm.model.contact.hertz_stiffness),
        bool(contact_loss),
        np.asarray(x0w, dtype=float),
        float(speed),
        float(asm.dt),
        int(n_steps),
        np.ascontiguousarray(r, dtype=float),
        asm.coef,
        u,
        v,
        a,
        uv,
        vv,
        av,
        Fall,
        active,
        pos[st.mid_bridge_dof] + BS,
        pos[st.mid_rail_dof] + BS,
        int(record_every),
        margin,
        float(asm.model.bridge.length),
        out["bd"],
        out["ba"],
        out["ra"],
        out["rel"],
        o_cb,
        o_F,
        o_sep,
        LIMIT_U,
        limit_F,
    )
    with _slp_vectorize():
        status, step = passage_kernel(*kargs)
    if status == 1:
        raise DivergenceError(
            "TRBI time integration diverged: non-finite or absurd state",
            step=int(step),
            time=float(step * asm.dt),
        )
    if status == 2:
        raise DivergenceError(
            "TRBI contact problem could not be solved", step=int(step), time=float(step * asm.dt)
        )
    steps = np.arange(n_rec) * record_every
    return KernelOutput(
        time=steps * asm.dt,
        bridge_displacement=out["bd"],
        bridge_acceleration=out["ba"],
        rail_acceleration=out["ra"],
        rail_bridge_displacement=out["rel"],
        carbody_acceleration=o_cb,
        contact_force=o_F,
        separation=o_sep,
        record_steps=steps,
    )
