"""The oracle: sees the true irregularity and picks the best action of the scenario by exhaustive search.

For ``n`` bands and ``K`` choices per band (leave plus the env's ``K - 1`` maintenance methods, read from
its action space) there are ``K**n`` actions (``3**8 = 6 561`` for the default 8 bands and two methods); a
full solve of each would be hours per scenario. The oracle uses the **linearity of the contact-preserving
system** instead:

1. Linear solves (``simulate(..., contact_loss=False)``, same model, speed and time step as the env's
   passage): the smooth track ``R(0)``, the untreated track ``R(r)`` and, for every band ``b`` and method
   ``m`` (every code but leave), the part the method removes, ``R(c_{b,m} - c_{b,0})`` — at most
   ``2 + (K - 1) n`` solves (18 for 8 bands and two methods, run as one :func:`tbi_env.simulate_batch`
   call; a treatment that changes nothing, a band at its quality floor or one the speed does not resolve,
   has the response 0 and is not solved). The treated
   profile of an action ``a`` is ``sum_b c_{b,a_b}``, so by linearity its
   response is ``R(r) + sum_{b: a_b != 0} [R(c_{b,a_b} - c_{b,0}) - R(0)]`` exactly (cubic-spline sampling
   of the irregularity at the wheels, the Newmark step and the initial static equilibrium are all linear
   in ``r``).
2. Superposition of the reward-relevant histories — central car body acceleration ``(n_t,)`` and the
   contact forces while on the bridge — for **all** ``K**n`` actions at once (vectorised in two halves of
   the bands: ``K**(n/2)`` blocks of ``K**(n/2)`` candidates), reduced to the summary values of
   :func:`tbi_env.physics.results.summarize` (peak ``|a|`` of the central car body, peak unloading ratio,
   contact lost), then the env's own ``reward_from_summary`` for each action.
3. **Contact loss.** Superposition is exact only while every wheel keeps contact. If the linear solution has
   ``F > 0`` everywhere (on the bridge and on the approach track), it *is* the nonlinear solution; if it has
   ``F <= 0`` somewhere, the nonlinear solution loses contact (otherwise it would equal the linear one). So
   the *contact lost* flag of the superposition is exact; only the peaks of such candidates are not. For those
   the reward has a proven upper bound — contact lost means ``F = 0`` somewhere (an unloading ratio of exactly
   1), a lift >= 0, and a comfort term <= 0 (the reward does not increase with car body acceleration,
   unloading or lift) — and the oracle runs **full nonlinear solves** (``contact_loss=True``) of the
   contact-losing candidates whose bound beats the best candidate so far, most promising first (ordered by an
   estimate: the linear peaks and a lift of about the linear solution's tension over the Hertz stiffness),
   until no remaining bound can win (in :func:`tbi_env.simulate_batch` chunks of up to 8 candidates, solved
   speculatively and replayed in this order: the same choice and counts as one solve after the other,
   :func:`select_best`). A loss of contact on the approach track only (the reward reads the bridge) makes a
   candidate's superposed reward inexact as well (:func:`contact_lost_off_bridge`), and a loss there first
   voids the argument above; such candidates get the bound of the exact linear peaks before the first loss of
   contact anywhere (:func:`first_loss_prefix`; or the cost term alone where that cannot win) and are searched
   like the others (version 4; version 3 took their superposed reward as exact, and chose such an action in 17
   of 500 training scenarios, 15 of them counted proven). The result is then *proven* optimal over all
   ``K**n`` actions (``proven=True``); if the cap ``max_full_solves`` is hit first it is the best found
   (``proven=False``, reported by the benchmark) — this happens when most actions lose contact, because the
   wheel-jump penalty grows with the lift height, which only a full solve gives, so the bound is loose there.
   A capped search also fully solves the all-leave action if it has not yet (one solve beyond the cap), so the
   oracle is never worse than do-nothing (version 3; version 2 lost to do-nothing on 1 of 200 test scenarios,
   by 0.43).
4. **Verification.** The chosen action is re-solved with the full nonlinear solver on exactly the profile
   ``env.step`` passes to the solver (``passage_profile(action)``), and the superposition error (linear
   prediction vs full solve) of its reward is recorded. The benchmark then
   runs the chosen action through the real ``env.step`` like every other policy.

The per-scenario result is cached on disk (JSON per scenario) when ``cache_dir`` is given.

Optimality is with respect to the single decision of the passage. With ``passages > 1`` the oracle is
myopic (best action for the current passage, with the current true track).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tbi_env.envs.maintenance import METHODS
from tbi_env.physics.results import HISTORY_FIELDS as _HIST_KEYS

ORACLE_VERSION = 4
"""Version of the oracle's search (part of the benchmark's cache key)."""

__all__ = [
    "BandResponses",
    "OraclePolicy",
    "OracleResult",
    "all_actions",
    "band_responses",
    "n_choices_of",
    "oracle_search",
    "contact_lost_off_bridge",
    "first_loss_prefix",
    "screen_actions",
]


#: Most actions :func:`all_actions` enumerates (``3**12``: 12 bands of the default model).
MAX_ACTIONS = len(METHODS) ** 12


def all_actions(n_bands: int, n_choices: int = len(METHODS)) -> np.ndarray:
    """Every action in {0, .., n_choices - 1}^n, shape ``(n_choices**n, n)``, in lexicographic order (band 0
    slowest). ``n_choices`` is the choices per band (leave plus the methods; default: the default model's,
    3)."""
    if isinstance(n_choices, bool) or not isinstance(n_choices, (int, np.integer)) or n_choices < 2:
        raise ValueError(f"n_choices must be an int >= 2, got {n_choices!r}")
    if (
        isinstance(n_bands, bool)
        or not isinstance(n_bands, (int, np.integer))
        or n_bands < 1
        or int(n_choices) ** int(n_bands) > MAX_ACTIONS
    ):
        raise ValueError(
            f"n_bands must be an int >= 1 with n_choices**n_bands <= {MAX_ACTIONS} "
            f"(n_choices = {int(n_choices)}), got {n_bands!r}"
        )
    grids = np.meshgrid(*([np.arange(int(n_choices))] * int(n_bands)), indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1).astype(np.int64)


def n_choices_of(env) -> int:
    """Choices per band of a ``TrackMaintenance`` env's ``MultiDiscrete`` action space (leave + methods)."""
    nvec = np.asarray(env.unwrapped.action_space.nvec)
    if nvec.ndim != 1 or nvec.size == 0 or np.any(nvec != nvec[0]):
        raise ValueError(
            f"the oracle needs a MultiDiscrete([k] * n_bands) action space, got nvec {nvec.tolist()}"
        )
    return int(nvec[0])


@dataclass(frozen=True, kw_only=True, eq=False)
class BandResponses:
    """Reward-relevant linear responses of one scenario.

    Attributes
    ----------
    base : np.ndarray
        (q,) response to the smooth track R(0): ``[carbody (n_t,), contact force on bridge (n_on,)]``
        [m/s², N].
    delta : np.ndarray
        (n_bands, n_choices, q) ``R(c_{b,m}) - R(0)`` for every band and action code, same layout
        (``delta[b, 0] = 0``).
    n_t : int
        Number of time samples (the first ``n_t`` entries are the car body acceleration).
    static_on : np.ndarray
        (n_on,) static wheel load of each on-bridge contact-force entry [N].
    n_linear_solves : int
        Linear solves made (a treatment that changes nothing is not solved: see :func:`band_responses`).
    histories : dict
        Full linear histories needed by :func:`tbi_env.physics.results.summarize` for R(0) and every
        (b, m) (keys ``(b, m)`` and ``"base"``), to summarise chosen actions exactly.
    off_base, off_delta : np.ndarray or None
        (q_off,) and (n_bands, n_choices, q_off): the contact forces *off* the bridge (every wheel and time
        step not in ``on_bridge``) [N], same superposition as ``base`` / ``delta``. The reward reads only
        on-bridge values, but a wheel that lifts off the approach track changes the on-bridge response
        too: superposition is exact only where these stay > 0 as well (:func:`contact_lost_off_bridge`).
    filtered : BandResponses or None
        For an env with the standard metrics (``TrackMaintenance-v1``, ``env.unwrapped.metrics``): the same
        superposition of the *filtered* quantities the v1 reward reads, in the same layout: the central car
        body's acceleration weighted with EN 12299's Wb [m/s²] and ``Q0 + lowpass(F - Q0)`` on the bridge,
        the wheel forces low-passed as EN 14363 prescribes [N] (both filters are linear, so the filtered
        response of an action is the sum of the filtered band responses). None for an env without metrics.
    """

    base: np.ndarray
    delta: np.ndarray
    n_t: int
    static_on: np.ndarray
    n_linear_solves: int
    histories: dict = field(repr=False)
    off_base: np.ndarray | None = field(default=None, repr=False)
    off_delta: np.ndarray | None = field(default=None, repr=False)
    filtered: BandResponses | None = field(default=None, repr=False)

    @property
    def n_bands(self) -> int:
        return int(self.delta.shape[0])

    @property
    def n_choices(self) -> int:
        """Choices per band (leave plus the methods)."""
        return int(self.delta.shape[1])


def _passage_kwargs(env) -> dict[str, Any]:
    kw = dict(env.unwrapped.passage_kwargs())
    kw.pop("contact_loss", None)
    return kw


def _solve_all(
    kw: dict[str, Any], profiles: Sequence[Any], *, n_threads: int | None = 1, **extra: Any
) -> list:
    """``simulate(**kw, **extra, irregularity=p)`` for every profile ``p``, in one
    :func:`tbi_env.simulate_batch` call: one ``PassageResult`` or ``DivergenceError`` per profile, in order.

    The passages are independent (same model, speed and time step: one batch of lanes); the results are
    those of the single-passage :func:`tbi_env.simulate`, bit for bit.
    """
    from tbi_env import simulate_batch
    from tbi_env.physics.batched import LANES, check_threads

    if not profiles:
        return []
    passages = [{"irregularity": p} for p in profiles]
    # full lane groups on the lane kernel, the remainder one by one: a lane group of fewer passages costs
    # nearly what a full one does (bench/batch.py); the bits are the same either way. None: the batch's own
    # default thread count, so that every thread gets a full group
    n_lanes = (len(passages) // LANES) * LANES if len(passages) >= LANES * check_threads(n_threads) else 0
    out: list = []
    for part, grouping in ((passages[:n_lanes], "lanes"), (passages[n_lanes:], "auto")):
        if part:
            out += simulate_batch(
                part, n_threads=n_threads, errors="return", grouping=grouping, **kw, **extra
            )
    return out


def _ok(res):
    """``res`` itself, or raise it when it is the solver failure of its passage."""
    if isinstance(res, BaseException):
        raise res
    return res


def _profile_like(p, r):
    return dataclasses.replace(p, r=np.asarray(r, dtype=float))


def band_responses(
    env,
    *,
    keep_histories: bool = False,
    n_threads: int | None = 1,
    off_bridge: bool = False,
    skip_unchanged: bool = True,
) -> BandResponses:
    """Linear responses of the untreated track and of every band's treatment (at most ``2 + (K - 1) n``
    solves).

    With ``L(r) = R(r) - R(0)`` the (linear) response to an irregularity ``r`` without the smooth-track part,
    the response to action ``a`` is ``R(r) + sum_{b: a_b != 0} L(c_{b,a_b} - c_{b,0})``, where ``r`` is the
    untreated (anti-aliased) profile ``sum_b c_{b,0}`` and ``c_{b,m}`` the band components of
    ``env.unwrapped.band_component(b, m)``. Solves: ``R(0)``, ``R(r)`` and ``R(c_{b,m} - c_{b,0})`` for
    every method code ``m`` (1 .. K - 1, ``K`` from the action space) whose ``c_{b,m} - c_{b,0}`` is not
    all zero (a band at its quality floor, or not resolved at the speed: its ``delta`` is exactly 0, what its
    solve would give, bit for bit). ``base`` holds ``R(r)``; ``delta[b, 0] = 0``.

    ``env`` must have been reset to the scenario. ``keep_histories`` keeps every full history (for
    :func:`superposed_summary`); ``off_bridge`` keeps the off-bridge contact forces (``off_base``,
    ``off_delta``, for :func:`contact_lost_off_bridge`). The solves run in one
    :func:`tbi_env.simulate_batch` call on ``n_threads`` threads (None: the machine's cores); the results
    do not depend on it. A failing solve raises as the sequential loop did: the first failure (or
    mismatching time grid) in solve order. ``skip_unchanged=False`` solves the treatments that change
    nothing as well (the same responses, bit for bit: for tests and ``bench/oracle.py``).
    """
    u = env.unwrapped
    kw = _passage_kwargs(env)
    nb = int(u.n_bands)
    k = n_choices_of(env)
    comps = [[u.band_component(b, m) for m in range(k)] for b in range(nb)]
    proto = comps[0][0]
    zero = _profile_like(proto, np.zeros_like(proto.r))
    untreated = _profile_like(proto, np.sum([comps[b][0].r for b in range(nb)], axis=0))
    # the 2 + (k - 1) n linear solves are independent (same model, speed and dt): one batch. A treatment
    # that changes nothing (a band at its quality floor, or not resolved at this speed) has an all-zero
    # difference profile, whose response is R(0) itself: it is not solved (its delta is exactly 0, as the
    # solve gave)
    removed = [(b, m) for b in range(nb) for m in range(1, k)]
    diffs = [comps[b][m].r - comps[b][0].r for b, m in removed]
    solved = [i for i, d in enumerate(diffs) if not skip_unchanged or np.any(d != 0.0)]
    profiles = [zero, untreated] + [_profile_like(proto, diffs[i]) for i in solved]
    results = _solve_all(kw, profiles, contact_loss=False, n_threads=n_threads)
    res0, res_r = _ok(results[0]), _ok(results[1])
    solves_of = dict(zip(solved, results[2:], strict=True))  # {index in removed: its solve}
    cv = res0.carbody_acceleration.shape[1] // 2  # central vehicle, as summarize()
    on = np.asarray(res0.on_bridge, dtype=bool)
    static_on = np.broadcast_to(np.asarray(res0.static_wheel_loads, dtype=float)[None, :], on.shape)[on]

    def off(res):
        return np.asarray(res.contact_force, dtype=float)[~on]

    def vec(res):
        return np.concatenate(
            [
                np.asarray(res.carbody_acceleration[:, cv], dtype=float),
                np.asarray(res.contact_force, dtype=float)[on],
            ]
        )

    metrics = getattr(u, "metrics", None)
    vec_f = None if metrics is None else _filtered_vector(metrics, res0, cv, on)

    def hist(res):
        return {k: np.asarray(getattr(res, k), dtype=float) for k in _HIST_KEYS}

    def check(res):
        if res.time.shape != res0.time.shape or not np.array_equal(res.on_bridge, res0.on_bridge):
            raise RuntimeError(
                "band responses do not share the time grid of the smooth solve (superposition impossible)"
            )

    check(res_r)
    v0 = vec(res0)
    base = vec(res_r)
    h0 = hist(res0)
    hists: dict = {
        "base": hist(res_r),
        "on_bridge": on,
        "static_wheel_loads": np.asarray(res0.static_wheel_loads),
        "central_vehicle": cv,
        "base_summary": res_r.summary(),
    }
    delta = np.zeros((nb, k, base.size))
    if vec_f is not None:
        vf0 = vec_f(res0)
        base_f = vec_f(res_r)
        delta_f = np.zeros((nb, k, base_f.size))
    f0_off = off(res0) if off_bridge else None
    off_base = off(res_r) if off_bridge else None
    off_delta = np.zeros((nb, k, off_base.size)) if off_bridge else None
    n_solves = 2
    if keep_histories:
        for b in range(nb):
            hists[(b, 0)] = {k: np.zeros_like(h0[k]) for k in _HIST_KEYS}
    for i, (b, m) in enumerate(removed):
        if i not in solves_of:  # not solved: every difference stays exactly 0 (+0.0, as x - x gives)
            if keep_histories:
                hists[(b, m)] = {k: np.zeros_like(h0[k]) for k in _HIST_KEYS}
            continue
        res = _ok(solves_of[i])  # in solve order: the first failure is the one the sequential loop raised
        n_solves += 1
        check(res)
        delta[b, m] = vec(res) - v0
        if vec_f is not None:
            delta_f[b, m] = vec_f(res) - vf0
        if off_bridge:
            off_delta[b, m] = off(res) - f0_off
        if keep_histories:
            h = hist(res)
            hists[(b, m)] = {k: h[k] - h0[k] for k in _HIST_KEYS}
    filtered = None
    if vec_f is not None:
        filtered = BandResponses(
            base=base_f,
            delta=delta_f,
            n_t=int(res0.time.size),
            static_on=static_on,
            n_linear_solves=0,
            histories={},
        )
    return BandResponses(
        base=base,
        delta=delta,
        n_t=int(res0.time.size),
        static_on=static_on,
        n_linear_solves=n_solves,
        histories=hists,
        off_base=off_base,
        off_delta=off_delta,
        filtered=filtered,
    )


def _filtered_vector(metrics, res0, cv: int, on: np.ndarray):
    """``vec_f(res)``: ``[Wb(carbody[:, cv]) (n_t,), (Q0 + lowpass(F - Q0))[on] (n_on,)]`` with the filters
    of ``metrics`` (:class:`tbi_env.envs.metrics.StandardMetrics`), at the sampling rate it uses."""
    from tbi_env.envs.metrics import lowpass, wb_filter

    t = np.asarray(res0.time, dtype=float)
    if t.size < 2:
        raise ValueError(f"a passage needs at least 2 records to be filtered, got {t.size}")
    fs = 1.0 / float(np.median(np.diff(t)))
    q0 = np.asarray(res0.static_wheel_loads, dtype=float)

    def vec_f(res):
        F = np.asarray(res.contact_force, dtype=float)
        dq = lowpass(
            F - q0[None, :], fs, metrics.wheel_force_cutoff_hz, int(metrics.wheel_force_filter_order), axis=0
        )
        return np.concatenate(
            [
                wb_filter(np.asarray(res.carbody_acceleration[:, cv], dtype=float), fs),
                (q0[None, :] + dq)[on],
            ]
        )

    return vec_f


def contact_lost_off_bridge(br: BandResponses, actions: np.ndarray | None = None) -> np.ndarray:
    """(n_a,) bool: the superposed linear response of each action has a contact force <= 0 somewhere *off*
    the bridge (the approach track), where :func:`screen_actions` does not look.

    The reward and ``contact_lost`` read only on-bridge values, but the nonlinear solve of such an action
    lifts a wheel off the approach and so differs from the superposition on the bridge too: its superposed
    reward is then an estimate, not exact (searched with a bound since oracle version 4; version 3 took it as
    exact). Exact and vectorised like :func:`screen_actions` (the same pruning of entries that cannot hold
    the minimum).
    """
    nb, k = br.n_bands, br.n_choices
    if actions is None:
        actions = all_actions(nb, k)
    actions = np.asarray(actions, dtype=np.int64)
    if br.off_base is None or br.off_delta is None:
        raise ValueError("contact_lost_off_bridge needs band_responses(..., off_bridge=True)")
    if br.off_base.size == 0:
        return np.zeros(actions.shape[0], dtype=bool)
    # one dummy car body entry (always 0) and the off-bridge forces as "contact entries" with P0 = 1 N
    q = br.off_base.size
    fake = BandResponses(
        base=np.r_[0.0, br.off_base],
        delta=np.concatenate([np.zeros((nb, k, 1)), br.off_delta], axis=2),
        n_t=1,
        static_on=np.ones(q),
        n_linear_solves=0,
        histories={},
    )
    return np.asarray(screen_actions(fake, actions)["contact_lost"], dtype=bool)


def first_loss_prefix(br: BandResponses, actions: np.ndarray, *, chunk: int = 64) -> dict[str, np.ndarray]:
    """Where each action's superposed linear response first loses contact, and its exact peaks before that.

    The only nonlinearity of the full solve is the contact that can open: up to the first record at which the
    linear solution has a contact force ``<= 0`` *anywhere* (on the bridge or on the approach track), the
    nonlinear solution is the linear one, record for record. Its peaks over the whole passage are therefore
    at least the linear peaks over the records before that one (the *prefix*), which gives a proven upper
    bound of the reward of a contact-losing action that holds wherever the contact is first lost
    (:func:`_search`, version 4).

    Parameters
    ----------
    br : BandResponses
        Of :func:`band_responses` with ``off_bridge=True``.
    actions : (n_c, n_bands) int array
        The actions to examine.
    chunk : int
        Actions superposed at once (memory ``chunk * q * 8`` bytes; the result does not depend on it).

    Returns
    -------
    dict
        ``first`` (n_c,) int: the first record with a contact force <= 0 anywhere (``n_t`` if none);
        ``on_bridge_first`` (n_c,) bool: a wheel on the bridge has a force <= 0 at that record;
        ``carbody_acceleration_max`` (n_c,) [m/s²]: peak ``|a|`` of the central car body before it;
        ``unloading_ratio_max`` (n_c,) [1]: ``1 - min F/P0`` on the bridge before it (0 with no record);
        ``carbody_acceleration_weighted_max`` (n_c,) [m/s²]: the same peak of the Wb-weighted acceleration
        of v1's standard metrics (a causal filter, so its prefix is exact as well; NaN without metrics).
    """
    if br.off_base is None or br.off_delta is None:
        raise ValueError("first_loss_prefix needs band_responses(..., off_bridge=True)")
    on = np.asarray(br.histories["on_bridge"], dtype=bool)  # (n_t, n_w)
    nt, nb = br.n_t, br.n_bands
    t_on = np.nonzero(on)[0]  # record of each on-bridge entry (entries in record order)
    t_off = np.nonzero(~on)[0]
    actions = np.asarray(actions, dtype=np.int64).reshape(-1, nb)
    n_c = actions.shape[0]
    inv = 1.0 / br.static_on
    rec = np.arange(nt)
    out = {
        "first": np.full(n_c, nt, dtype=np.int64),
        "on_bridge_first": np.zeros(n_c, dtype=bool),
        "carbody_acceleration_max": np.zeros(n_c),
        "unloading_ratio_max": np.zeros(n_c),
        "carbody_acceleration_weighted_max": np.full(n_c, np.nan),
    }

    def superpose(base, delta, a):  # (c, q)
        tot = np.repeat(base[None, :], a.shape[0], axis=0)
        for b in range(nb):
            tot += delta[b, a[:, b]]
        return tot

    for s0 in range(0, n_c, max(1, int(chunk))):
        a = actions[s0 : s0 + max(1, int(chunk))]
        sl = slice(s0, s0 + a.shape[0])
        tot = superpose(br.base, br.delta, a)
        f_off = superpose(br.off_base, br.off_delta, a)
        first_on = np.where(tot[:, nt:] <= 0.0, t_on[None, :], nt).min(axis=1, initial=nt)
        first_off = np.where(f_off <= 0.0, t_off[None, :], nt).min(axis=1, initial=nt)
        first = np.minimum(first_on, first_off)
        before = rec[None, :] < first[:, None]  # (c, n_t)
        out["first"][sl] = first
        out["on_bridge_first"][sl] = (first_on == first) & (first < nt)
        out["carbody_acceleration_max"][sl] = np.where(before, np.abs(tot[:, :nt]), 0.0).max(axis=1)
        g = np.where(t_on[None, :] < first[:, None], tot[:, nt:] * inv[None, :], np.inf).min(
            axis=1, initial=np.inf
        )
        out["unloading_ratio_max"][sl] = np.where(np.isfinite(g), 1.0 - g, 0.0)
        if br.filtered is not None:
            w = superpose(br.filtered.base[:nt], br.filtered.delta[:, :, :nt], a)
            out["carbody_acceleration_weighted_max"][sl] = np.where(before, np.abs(w), 0.0).max(axis=1)
    return out


def _prune(br: BandResponses) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the car body and contact entries that can hold an extreme for *some* action (exact).

    Entry ``j`` of any action lies in ``[lo_j, hi_j] = base_j + sum_b [min_m, max_m] delta[b, m, j]``.
    Car body: every action's ``max_j |a_j|`` is at least ``T = max_j L_j`` (``L_j`` the least ``|a|`` in the
    interval), so entries whose largest possible ``|a|`` is below ``T`` are never the maximum. Contact:
    with ``g = F / P0`` every action's ``min_j g_j`` is at most ``T = min_j hi_j``, so entries with
    ``lo_j > T`` are never the minimum. The kept entries give the same extremes for every action.
    """
    nt = br.n_t
    lo = br.base + br.delta.min(axis=1).sum(axis=0)
    hi = br.base + br.delta.max(axis=1).sum(axis=0)
    a_lo, a_hi = lo[:nt], hi[:nt]
    least = np.where((a_lo <= 0) & (a_hi >= 0), 0.0, np.minimum(np.abs(a_lo), np.abs(a_hi)))
    most = np.maximum(np.abs(a_lo), np.abs(a_hi))
    keep_a = np.flatnonzero(most >= least.max())
    inv = 1.0 / br.static_on
    g_lo, g_hi = lo[nt:] * inv, hi[nt:] * inv
    keep_f = np.flatnonzero(g_lo <= g_hi.min()) if g_lo.size else np.zeros(0, dtype=np.int64)
    return keep_a, keep_f


def screen_actions(
    br: BandResponses, actions: np.ndarray | None = None, *, prune: bool = True
) -> dict[str, np.ndarray]:
    """Superposed reward-relevant summary values for every action (vectorised, exact).

    Returns
    -------
    dict
        ``actions`` (n_a, n_bands), ``carbody_acceleration_max`` (n_a,) [m/s²],
        ``unloading_ratio_max`` (n_a,) [1], ``load_ratio_min`` (n_a,) [1] (smallest F / P0 on the
        bridge), ``contact_lost`` (n_a,) bool: the values :func:`~tbi_env.physics.results.summarize`
        gives for the superposed linear response (``unloading_ratio_max = 1 - min F/P0``,
        ``contact_lost = min F <= 0``). ``prune`` drops the entries that cannot hold an extreme for any
        action (:func:`_prune`; exact, only faster).
    """
    nb, k = br.n_bands, br.n_choices
    if actions is None:
        actions = all_actions(nb, k)
    actions = np.asarray(actions, dtype=np.int64)
    nt = br.n_t
    if prune:
        ka, kf = _prune(br)
    else:
        ka, kf = np.arange(nt), np.arange(br.base.size - nt)
    inv = 1.0 / br.static_on[kf]
    # scaled, pruned layout: [car body (ka), contact force / P0 (kf)]
    base = np.r_[br.base[:nt][ka], br.base[nt:][kf] * inv]
    delta = np.concatenate([br.delta[:, :, :nt][:, :, ka], br.delta[:, :, nt:][:, :, kf] * inv], axis=2)
    na = ka.size
    n_a = actions.shape[0]
    cb = np.empty(n_a)
    gmin = np.empty(n_a)
    h = nb // 2
    wa = k ** np.arange(h)[::-1]
    key_a = actions[:, :h] @ wa if h else np.zeros(n_a, dtype=np.int64)
    # all sums over the second half of the bands, once: (k**(nb-h), q)
    tails = all_actions(nb - h, k) if nb - h else np.zeros((1, 0), dtype=np.int64)
    wb = k ** np.arange(nb - h)[::-1]
    sum_b = np.zeros((tails.shape[0], base.size))
    for j, b in enumerate(range(h, nb)):
        sum_b += delta[b, tails[:, j]]
    key_b = actions[:, h:] @ wb if nb - h else np.zeros(n_a, dtype=np.int64)
    order = np.argsort(key_a, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(key_a[order]) != 0])
    ends = np.r_[starts[1:], n_a]
    for s_, e in zip(starts, ends, strict=True):
        idx = order[s_:e]
        a0 = actions[idx[0], :h]
        part_a = base + (delta[np.arange(h), a0].sum(axis=0) if h else 0.0)  # (q,)
        tot = part_a[None, :] + sum_b[key_b[idx]]  # (k, q)
        cb[idx] = np.max(np.abs(tot[:, :na]), axis=1) if na else 0.0
        if kf.size:
            g = tot[:, na:]
            gmin[idx] = g.min(axis=1)
        else:
            gmin[idx] = np.nan
    return {
        "actions": actions,
        "carbody_acceleration_max": cb,
        "unloading_ratio_max": 1.0 - gmin,
        "load_ratio_min": gmin,
        "contact_lost": gmin <= 0.0,
        "n_entries_kept": int(na + kf.size),
        "n_entries": int(br.base.size),
    }


def superposed_summary(br: BandResponses, action: Sequence[int]) -> dict[str, Any]:
    """Full :func:`~tbi_env.physics.results.summarize` of the superposed linear response of one action."""
    from tbi_env.physics.results import summarize

    h = br.histories
    if (0, 0) not in h:
        raise ValueError("superposed_summary needs band_responses(..., keep_histories=True)")
    tot = {k: h["base"][k] + sum(h[(b, int(m))][k] for b, m in enumerate(action)) for k in _HIST_KEYS}
    return summarize(
        on_bridge=h["on_bridge"],
        static_wheel_loads=h["static_wheel_loads"],
        central_vehicle=h["central_vehicle"],
        **tot,
    )


@dataclass(frozen=True, kw_only=True)
class OracleResult:
    """Best action of one scenario (passage) and how it was found.

    Attributes
    ----------
    action : tuple of int
        The chosen action.
    reward : float
        Its reward from the full nonlinear solve (verification).
    predicted_reward : float
        Its reward predicted by superposition (exact when contact is kept).
    superposition_error : float
        ``|predicted_reward - reward|`` of the chosen action [-] (0 up to rounding when contact is kept;
        meaningless when the chosen action loses contact, see ``chosen_keeps_contact``).
    proven : bool
        True when the action is proven best over all ``K**n`` actions (see the module docstring).
    n_candidates, n_linear_solves, n_full_solves : int
        Actions screened, linear solves, full nonlinear solves (verification included).
    n_contact_lost : int
        Candidates whose superposed response loses contact.
    wall_time_s : float
    """

    action: tuple
    reward: float
    predicted_reward: float
    superposition_error: float
    proven: bool
    n_candidates: int
    n_linear_solves: int
    n_full_solves: int
    n_contact_lost: int
    wall_time_s: float
    runner_up: dict | None = None
    chosen_keeps_contact: bool = True  # the chosen action keeps every wheel in contact (superposition exact)

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["action"] = [int(a) for a in self.action]
        return d

    @staticmethod
    def from_json(d) -> OracleResult:
        d = dict(d)
        d["action"] = tuple(int(a) for a in d["action"])
        return OracleResult(**d)


_SOLVER_ERRORS = (FloatingPointError, ArithmeticError, np.linalg.LinAlgError)


def _solver_errors():
    from tbi_env.physics.errors import DivergenceError

    return (DivergenceError, *_SOLVER_ERRORS)


def _full_solve_outcome(env, profile, action) -> tuple[float, dict[str, float], dict | None]:
    """``(reward, terms, summary)`` of ``action`` from the full solve of ``profile``; a solver failure scores
    as in ``env.step`` (summary None)."""
    from tbi_env import simulate

    u = env.unwrapped
    kw = dict(u.passage_kwargs())
    a = np.asarray(action, dtype=np.int64)
    try:
        summary = _reward_summary(u, simulate(**kw, irregularity=profile))
    except _solver_errors():
        summary = None
    r, terms = u.reward_from_summary(summary, a)
    return float(r), dict(terms), summary


def _reward_summary(u, res) -> dict | None:
    """The summary ``env.step`` scores for the solve ``res``: ``res.summary()``, joined by the standard
    metrics for an env that has them (v1; None when the solve failed as ``env.step`` judges it)."""
    if getattr(u, "metrics", None) is None:
        return res.summary()
    return u.step_summary(res)


def _full_solve_reward(env, profile, action) -> tuple[float, dict | None]:
    """Reward of ``action`` from the full solve of ``profile``; a solver failure scores as in ``env.step``."""
    r, _, summary = _full_solve_outcome(env, profile, action)
    return r, summary


def _full_solve_outcomes(
    env, actions: Sequence[Sequence[int]], *, n_threads: int | None = 1
) -> list[tuple[float, dict[str, float]]]:
    """``(reward, terms)`` of ``actions`` from full solves of their passage profiles, in one
    :func:`tbi_env.simulate_batch` call; each equals :func:`_full_solve_outcome` of that action (a
    diverging passage scores as in ``env.step``; any other solver error of the batch reruns the passages
    one by one, so that each failure is scored on its own)."""
    u = env.unwrapped
    acts = [np.asarray(a, dtype=np.int64) for a in actions]
    profiles = [_passage_profile(u, a) for a in acts]
    try:
        results = _solve_all(dict(u.passage_kwargs()), profiles, n_threads=n_threads)
    except _SOLVER_ERRORS:
        return [_full_solve_outcome(env, p, a)[:2] for p, a in zip(profiles, acts, strict=True)]
    out = []
    for res, a in zip(results, acts, strict=True):
        summary = None if isinstance(res, BaseException) else _reward_summary(u, res)
        r, terms = u.reward_from_summary(summary, a)
        out.append((float(r), dict(terms)))
    return out


def _full_solve_rewards(env, actions: Sequence[Sequence[int]], *, n_threads: int | None = 1) -> list[float]:
    """Rewards of ``actions`` from full solves of their passage profiles (:func:`_full_solve_outcomes`)."""
    return [r for r, _ in _full_solve_outcomes(env, actions, n_threads=n_threads)]


def _passage_profile(u, action):
    a = np.asarray(action, dtype=np.int64)
    if hasattr(u, "passage_profile"):
        return u.passage_profile(a)
    return u.treated_sample(a).profile()


@dataclass(kw_only=True, eq=False)
class _Search:
    """Everything :func:`_search` learnt about one scenario: what :func:`oracle_search` reports and what
    :func:`agents.full_feedback.full_feedback` records (one code path for both).

    ``fallback`` (a reason) when a linear solve failed: then ``actions`` are the fallback candidates, all
    fully solved, and ``lin``/``lost``/``upper_bound``/``lin_terms`` are None.
    """

    actions: np.ndarray  # (n_a, n_bands)
    lin: np.ndarray | None  # (n_a,) superposed reward (exact where not lost, an estimate where lost)
    lin_terms: list[dict[str, float]] | None  # (n_a) reward terms of ``lin``
    lost: np.ndarray | None  # (n_a,) superposed response loses contact
    upper_bound: np.ndarray | None  # (n_a,) proven upper bound of the true reward (= lin where not lost)
    full_rewards: dict[int, float]  # {i: reward} of the full solves select_best counts
    full_terms: dict[int, dict[str, float]]  # {i: terms} of every full solve made (speculative included)
    best_index: int
    best_reward: float  # from the full solve (verification)
    proven: bool
    n_full_solves: int  # select_best's full solves plus the verification solve (if one was needed)
    n_linear_solves: int
    fallback: str | None = None
    responses: BandResponses | None = None
    lost_off_bridge: np.ndarray | None = None  # (n_a,) lost on the approach track only (part of ``lost``)


def _fallback_core(env, n_threads: int | None = 1) -> _Search:
    """When a linear solve fails: the best of a small candidate set by full solves (not proven)."""
    u = env.unwrapped
    nb = int(u.n_bands)
    cands = [np.zeros(nb, dtype=np.int64)]
    for b in range(nb):
        for m in range(1, n_choices_of(env)):
            a = np.zeros(nb, dtype=np.int64)
            a[b] = m
            cands.append(a)
    outs = _full_solve_outcomes(env, cands, n_threads=n_threads)  # one batch of independent solves
    best_i = -1
    for i, (r, _) in enumerate(outs):
        if best_i < 0 or r > outs[best_i][0]:
            best_i = i
    return _Search(
        actions=np.asarray(cands, dtype=np.int64),
        lin=None,
        lin_terms=None,
        lost=None,
        upper_bound=None,
        full_rewards={i: r for i, (r, _) in enumerate(outs)},
        full_terms={i: t for i, (_, t) in enumerate(outs)},
        best_index=best_i,
        best_reward=float(outs[best_i][0]),
        proven=False,
        n_full_solves=len(cands),
        n_linear_solves=0,
    )


def _fallback_search(env, t0, reason: str) -> OracleResult:
    """When a linear solve fails: the best of a small candidate set by full solves (not proven)."""
    s = _fallback_core(env, n_threads=1)
    return OracleResult(
        action=tuple(int(x) for x in s.actions[s.best_index]),
        reward=s.best_reward,
        predicted_reward=float("nan"),
        superposition_error=float("nan"),
        proven=False,
        n_candidates=int(s.actions.shape[0]),
        n_linear_solves=0,
        n_full_solves=s.n_full_solves,
        n_contact_lost=0,
        wall_time_s=time.perf_counter() - t0,
        runner_up={"fallback": reason},
    )


def _check_search_args(max_full_solves, batch_size) -> int:
    if int(max_full_solves) < 0:
        raise ValueError(f"max_full_solves must be >= 0, got {max_full_solves}")
    if int(batch_size) < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    return int(batch_size)


def _search(
    env,
    *,
    max_full_solves: int = 64,
    batch_size: int = 8,
    n_threads: int | None = 1,
) -> _Search:
    """The oracle's search of the env's current scenario/passage (see :func:`oracle_search`): linear
    screening of every action, the bounds, :func:`select_best`'s full solves and the verification solve of
    the chosen action. Raises like the linear solves when they fail (the caller falls back)."""
    batch_size = _check_search_args(max_full_solves, batch_size)
    u = env.unwrapped
    br = band_responses(env, n_threads=n_threads, off_bridge=True)
    scr = screen_actions(br)
    actions = scr["actions"]
    n_a = actions.shape[0]
    template = dict(br.histories["base_summary"])
    metrics = getattr(u, "metrics", None)
    # v1 (standard metrics): the filtered quantities superpose as the raw ones do (linear filters)
    scr_f = None if br.filtered is None else screen_actions(br.filtered)

    def reward_of(cb, ur, lost, a, sep, cbw=0.0, uf=0.0, lift=0.0):
        s = dict(template)
        s.update(
            carbody_acceleration_max=float(cb),
            unloading_ratio_max=float(ur),
            contact_lost=bool(lost),
            separation_max=float(sep),
        )
        if metrics is not None:  # kept contact: no lift; lost: the estimate (or the bound) given
            s.update(
                carbody_acceleration_weighted_max=float(cbw),
                unloading_ratio_filtered_max=float(uf),
                wheel_lifted=bool(lift >= metrics.lift_height_min_m and lift > 0.0),
                wheel_lift_max=float(lift),
            )
        r, terms = u.reward_from_summary(s, a)
        return float(r), terms

    lost_on = np.asarray(scr["contact_lost"], dtype=bool)  # the superposition loses contact on the bridge
    # ... or only on the approach track (version 4: such a reward is not exact either)
    off_any = contact_lost_off_bridge(br, actions)
    lost_off = off_any & ~lost_on
    lost = lost_on | lost_off
    # kept contact: exact. Lost contact: an estimate for the search order only — unloading ratio 1 and a
    # lift of about the linear solution's tension over the Hertz stiffness (-min(F/P0) * P0 / k_H)
    import tbi_env

    k_h = float(tbi_env.load_model(_passage_kwargs(env)["model"]).contact.hertz_stiffness)
    lift = np.maximum(0.0, -scr["load_ratio_min"]) * float(np.mean(br.static_on)) / k_h  # (n_a,) [m]

    def filtered(i):  # v1's filtered metrics of action i (kept contact: exact; lost: an estimate)
        if scr_f is None:
            return {}
        uf = float(scr_f["unloading_ratio_max"][i])
        return {
            "cbw": float(scr_f["carbody_acceleration_max"][i]),
            "uf": min(uf, 1.0) if lost_on[i] else uf,
            "lift": float(lift[i]) if lost_on[i] else 0.0,
        }

    # the search's estimate where contact is lost (exact where it is kept): the linear peaks, and for a loss
    # on the bridge unloading ratio 1 and the estimated lift
    lin_out = [
        reward_of(
            scr["carbody_acceleration_max"][i],
            1.0 if lost_on[i] else scr["unloading_ratio_max"][i],
            lost_on[i],
            actions[i],
            lift[i] if lost_on[i] else -1e-6,
            **filtered(i),
        )
        for i in range(n_a)
    ]
    lin = np.array([r for r, _ in lin_out])
    # proven upper bounds of the contact-losing candidates, for a reward that does not increase with car body
    # acceleration, unloading or lift:
    # - cost only (no exposure at all): always valid;
    # - where the superposition first loses contact on the bridge (so wherever it keeps contact on the
    #   approach), the full solve loses it there too: unloading ratio exactly 1, no car body acceleration,
    #   no lift (v1 judges the *filtered* wheel forces, which a lifting wheel need not drive to full
    #   unloading: there this bound is the cost term alone);
    # - the exact linear peaks before the first loss of contact anywhere (first_loss_prefix): the full
    #   solve's peaks are at least these (v1: the Wb-weighted car body peak; its filtered unloading, a
    #   zero-phase filter, is taken as 0).
    ub = lin.copy()
    for i in np.flatnonzero(lost_on):
        ub[i] = reward_of(0.0, 1.0, True, actions[i], 0.0)[0]
    bridge_ub = ub.copy()  # the contact-lost-on-the-bridge bound (valid where the first loss is there)
    off_i = np.flatnonzero(off_any)  # a loss on the approach: the first one may be there
    if off_i.size:
        kept = np.flatnonzero(~lost)
        best_kept = float(lin[kept].max()) if kept.size else -math.inf
        for i in off_i:
            ub[i] = reward_of(0.0, 0.0, False, actions[i], -1e-6)[0]
        # the prefix bound only where the cost-only one could win
        need = off_i[ub[off_i] > best_kept]
        if need.size:
            pre = first_loss_prefix(br, actions[need])
            for j, i in enumerate(need):
                cbw = pre["carbody_acceleration_weighted_max"][j]
                b = reward_of(
                    pre["carbody_acceleration_max"][j],
                    pre["unloading_ratio_max"][j],
                    False,
                    actions[i],
                    -1e-6,
                    cbw=0.0 if not np.isfinite(cbw) else cbw,
                )[0]
                if pre["on_bridge_first"][j]:  # so lost_on[i]: bridge_ub[i] is that bound
                    b = min(b, bridge_ub[i])
                ub[i] = min(ub[i], b)

    def profile_of(a):  # exactly the profile env.step passes to the solver
        return _passage_profile(u, a)

    leave = np.flatnonzero(~actions.any(axis=1))  # the all-leave action (do-nothing)
    full_terms: dict[int, dict[str, float]] = {}

    def one_reward(i):
        r, terms, _ = _full_solve_outcome(env, profile_of(actions[i]), actions[i])
        full_terms[int(i)] = terms
        return r

    def batch_rewards(idx):
        outs = _full_solve_outcomes(env, [actions[i] for i in idx], n_threads=n_threads)
        for i, (_, terms) in zip(idx, outs, strict=True):
            full_terms[int(i)] = terms
        return [r for r, _ in outs]

    sel = select_best(
        lin,
        lost,
        ub,
        one_reward,
        max_full_solves=max_full_solves,
        always=leave,
        batch_size=batch_size,
        full_reward_batch=None if batch_size <= 1 else batch_rewards,
    )
    best_i, full_rewards = sel["index"], dict(sel["full_rewards"])
    n_full, proven = sel["n_full_solves"], sel["proven"]
    if best_i in full_rewards:
        r_full = full_rewards[best_i]
    else:
        a_best = actions[best_i]
        r_full, terms, _ = _full_solve_outcome(env, profile_of(a_best), a_best)
        full_terms[int(best_i)] = terms
        n_full += 1
    return _Search(
        actions=actions,
        lin=lin,
        lin_terms=[t for _, t in lin_out],
        lost=np.asarray(lost, dtype=bool),
        upper_bound=ub,
        full_rewards=full_rewards,
        full_terms=full_terms,
        best_index=int(best_i),
        best_reward=float(r_full),
        proven=bool(proven),
        n_full_solves=int(n_full),
        n_linear_solves=br.n_linear_solves,
        responses=br,
        lost_off_bridge=lost_off,
    )


def oracle_search(
    env, *, max_full_solves: int = 64, log=None, batch_size: int = 8, n_threads: int | None = 1
) -> OracleResult:
    """Best action for the env's current scenario/passage (see the module docstring).

    Parameters
    ----------
    env : gymnasium.Env
        A ``TrackMaintenance`` env that has been reset (its state is not changed).
    max_full_solves : int
        Cap on the full nonlinear solves of contact-losing candidates (>= 0).
    batch_size : int
        Full solves of candidates run in :func:`tbi_env.simulate_batch` chunks of this many (speculative,
        see :func:`select_best`; 1: one by one). The result (action, rewards, ``proven``, counts) does not
        depend on it.
    n_threads : int or None
        Threads of each batch (None: the machine's cores). 1 by default: the benchmark runs one oracle per
        worker process. The result does not depend on it.
    """
    _check_search_args(max_full_solves, batch_size)
    t0 = time.perf_counter()
    try:
        s = _search(env, max_full_solves=max_full_solves, batch_size=batch_size, n_threads=n_threads)
    except _solver_errors() as exc:  # a linear solve failed: no superposition for this scenario
        return _fallback_search(env, t0, f"{type(exc).__name__}: {exc}")
    return _oracle_result(s, t0)


def _oracle_result(s: _Search, t0: float) -> OracleResult:
    """The :class:`OracleResult` of a (non-fallback) :func:`_search`."""
    lin, lost, actions, best_i = s.lin, s.lost, s.actions, s.best_index
    # runner-up by prediction, for the record
    order = np.argsort(-np.where(lost, -np.inf, lin))
    ru = next((int(j) for j in order if j != best_i), None)
    runner = (
        None
        if ru is None or not np.isfinite(lin[ru])
        else {"action": [int(x) for x in actions[ru]], "predicted_reward": float(lin[ru])}
    )
    return OracleResult(
        action=tuple(int(x) for x in actions[best_i]),
        reward=float(s.best_reward),
        predicted_reward=float(lin[best_i]),
        superposition_error=float(abs(lin[best_i] - s.best_reward)),
        proven=bool(s.proven),
        n_candidates=int(actions.shape[0]),
        n_linear_solves=s.n_linear_solves,
        n_full_solves=s.n_full_solves,
        n_contact_lost=int(lost.sum()),
        wall_time_s=time.perf_counter() - t0,
        runner_up=runner,
        chosen_keeps_contact=not bool(lost[best_i]),
    )


def select_best(
    lin,
    lost,
    upper_bound,
    full_reward,
    *,
    max_full_solves: int = 64,
    always: Sequence[int] = (),
    full_reward_batch=None,
    batch_size: int = 8,
) -> dict[str, Any]:
    """Pick the best candidate from exact linear rewards and bounded contact-losing ones.

    Parameters
    ----------
    lin : (n_a,) array
        Superposed (linear) reward of every candidate; exact where ``lost`` is False, an estimate (search
        order only) where it is True.
    lost : (n_a,) bool array
        Candidates whose superposed response loses contact (their true reward needs a full solve).
    upper_bound : (n_a,) array
        Proven upper bound of the true reward of the contact-losing candidates.
    full_reward : callable
        ``full_reward(i) -> float``, the true reward of candidate ``i`` (a full nonlinear solve).
    max_full_solves : int
        Cap on the full solves the search counts (``n_full_solves``).
    always : sequence of int
        Candidates that are fully solved (beyond the cap) when the cap stopped the search and their bound
        could still win — the oracle passes the all-leave action, so it is never beaten by do-nothing.
    full_reward_batch : callable, optional
        ``full_reward_batch(list of i) -> list of float``, the true rewards of several candidates at once
        (one batch of independent solves). When given, the search solves **speculatively** in chunks: the
        next candidates the sequential search would solve if the best so far did not improve, 1, 2, 4, ...
        at most ``batch_size`` per chunk (growing, since most searches stop after one or two solves). The
        decisions are then replayed in the sequential order on these rewards, so the chosen
        candidate, ``proven``, ``full_rewards`` and ``n_full_solves`` are exactly those of the sequential
        search; only candidates that a better reward found within a chunk would have skipped cost an extra
        (uncounted) solve, reported as ``n_speculative_solves``.
    batch_size : int
        Largest speculative chunk (>= 1).

    Returns
    -------
    dict
        ``index`` (best candidate), ``reward`` (its true reward where known, else the linear one),
        ``full_rewards`` ({i: reward} of the solved ones), ``n_full_solves``, ``proven`` (no unsolved
        candidate can beat it) and ``n_speculative_solves`` (solves beyond ``n_full_solves``; 0 without
        ``full_reward_batch``).
    """
    if int(batch_size) < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    lin = np.asarray(lin, dtype=float)
    lost = np.asarray(lost, dtype=bool)
    ub = np.asarray(upper_bound, dtype=float)
    best_i, best_r = -1, -math.inf
    kept = np.flatnonzero(~lost)
    if kept.size:
        best_i = int(kept[np.argmax(lin[kept])])
        best_r = float(lin[best_i])
    full: dict[int, float] = {}
    solved: dict[int, float] = {}  # every solve made, speculative ones included
    proven = True
    cand = np.flatnonzero(lost & (ub > best_r))
    cand = cand[np.argsort(-lin[cand], kind="stable")]  # most promising first (by the estimate)
    # the largest bound among the candidates not yet solved, for the stopping rule
    rest_ub = np.maximum.accumulate(ub[cand][::-1])[::-1] if cand.size else cand
    cap = int(max_full_solves)
    n_chunks = [0]

    def reward(j: int, i: int) -> float:
        """True reward of candidate ``i`` (at position ``j`` of ``cand``; -1: an ``always`` one)."""
        if i not in solved:
            if full_reward_batch is None or j < 0:
                solved[i] = float(full_reward(i))
            else:
                # the candidates the sequential search solves from position j on if best_r stays as it is
                # (it only grows, which can only skip some of them): never one it would not consider
                chunk = []
                for jj in range(j, cand.size):
                    ii = int(cand[jj])
                    if rest_ub[jj] <= best_r or len(full) + len(chunk) >= cap:
                        break
                    if ub[ii] <= best_r or ii in solved:
                        continue
                    chunk.append(ii)
                    if len(chunk) >= min(int(batch_size), 2 ** n_chunks[0]):
                        break
                n_chunks[0] += 1
                rs = list(full_reward_batch(chunk))
                if len(rs) != len(chunk):
                    raise RuntimeError(
                        f"full_reward_batch returned {len(rs)} rewards for {len(chunk)} candidates"
                    )
                solved.update({ii: float(r) for ii, r in zip(chunk, rs, strict=True)})
        return solved[i]

    for j, i in enumerate(cand):
        if rest_ub[j] <= best_r:
            break
        if ub[i] <= best_r:
            continue
        if len(full) >= cap:
            proven = False
            break
        r = reward(j, int(i))
        full[int(i)] = r
        if r > best_r:
            best_i, best_r = int(i), r
    if not proven:
        for i in always:
            i = int(i)
            if i not in full and lost[i] and ub[i] > best_r:
                r = reward(-1, i)
                full[i] = r
                if r > best_r:
                    best_i, best_r = i, r
    if best_i < 0:
        raise RuntimeError("oracle: no candidate could be evaluated (raise max_full_solves)")
    return {
        "index": best_i,
        "reward": best_r,
        "full_rewards": full,
        "n_full_solves": len(full),
        "proven": proven,
        "n_speculative_solves": len(solved) - len(full),
    }


class OraclePolicy:
    """The oracle as a policy: ``observe_env(env)`` searches the current scenario, ``predict`` returns it.

    Privileged: the evaluation loop calls ``observe_env`` before every ``predict`` (other policies do not
    have it). Picklable (holds only its settings and a cache folder).

    Parameters
    ----------
    cache_dir : str or Path, optional
        Folder for per-scenario results (``<split>_<index>_p<passage>.json``).
    max_full_solves : int
        See :func:`oracle_search`.
    """

    name = "oracle"

    def __init__(self, cache_dir=None, max_full_solves: int = 64):
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.max_full_solves = int(max_full_solves)
        self._action: np.ndarray | None = None
        self.last_result: OracleResult | None = None
        self._new_results: dict[str, dict] = {}  # result files of this process, not yet exported

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_new_results"] = {}  # a copy sent to a worker starts with nothing to export
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.__dict__.setdefault("_new_results", {})

    def export_results(self) -> dict[str, dict]:
        """``{file name: OracleResult.to_json()}`` of the scenarios searched (or read from the cache) since
        the last call, and forget them — what a worker (a process, a cluster node) sends back with its
        episodes, so the caller's result folder is complete wherever the searches ran
        (:meth:`import_results`)."""
        out, self._new_results = self._new_results, {}
        return out

    def import_results(self, files: dict[str, dict]) -> None:
        """Write the result files of :meth:`export_results` into this policy's ``cache_dir`` (each
        atomically; a file already there is kept: the search is deterministic)."""
        if self.cache_dir is None:
            return
        for name, res in files.items():
            if Path(name).name != name or not name.endswith(".json"):
                raise ValueError(f"import_results: {name!r} is not a result file name")
            path = self.cache_dir / name
            if path.is_file():
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(res))
            tmp.replace(path)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "max_full_solves": self.max_full_solves,
            "cache_dir": None if self.cache_dir is None else str(self.cache_dir),
        }

    def _cache_path(self, env) -> Path | None:
        if self.cache_dir is None:
            return None
        u = env.unwrapped
        sid = getattr(u, "scenario_id", None)
        if sid is None:
            return None
        d = sid.to_dict() if hasattr(sid, "to_dict") else dict(sid)
        p = int(getattr(u, "passage", 0) or 0)
        return self.cache_dir / f"{d['split']}_{int(d['index'])}_v{int(d.get('version', 0))}_p{p}.json"

    @staticmethod
    def cached_results(cache_dir, split: str, scenarios: Sequence[int]) -> dict[int, dict]:
        """``{scenario: OracleResult.to_json()}`` of the first passage of ``scenarios`` found in ``cache_dir``
        (the files :meth:`observe_env` writes; the highest scenario-set version when there are several)."""
        out = {}
        for k in scenarios:
            hits = sorted(Path(cache_dir).glob(f"{split}_{int(k)}_v*_p0.json"))
            if hits:
                out[int(k)] = json.loads(hits[-1].read_text())
        return out

    def observe_env(self, env) -> OracleResult:
        """Find (or load from the cache) the best action for the env's current scenario and passage."""
        path = self._cache_path(env)
        if path is not None and path.is_file():
            res = OracleResult.from_json(json.loads(path.read_text()))
        else:
            res = oracle_search(env, max_full_solves=self.max_full_solves)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(".tmp")
                tmp.write_text(json.dumps(res.to_json()))
                tmp.replace(path)
        self.last_result = res
        if path is not None:
            self.__dict__.setdefault("_new_results", {})[path.name] = res.to_json()
        self._action = np.asarray(res.action, dtype=np.int64)
        return res

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self._action is None:
            raise RuntimeError(
                "OraclePolicy.predict needs observe_env(env) first (it is a privileged policy)"
            )
        obs = np.asarray(observation)
        if obs.ndim == 2:
            if obs.shape[0] != 1:
                raise ValueError("OraclePolicy serves one env at a time (observe_env per env)")
            return self._action[None, :].copy(), state
        return self._action.copy(), state


# --------------------------------------------------------------------------------------------------
# How exact is the superposition? ``python -m agents.oracle --check``
# --------------------------------------------------------------------------------------------------
def superposition_check(
    env_kwargs=None,
    *,
    scenarios=range(3),
    n_actions: int = 8,
    split: str = "validation",
    seed: int = 0,
    n_threads: int | None = 1,
) -> dict[str, Any]:
    """Superposed vs fully solved responses for random actions on a few scenarios.

    For each scenario: the band responses, then ``n_actions`` random actions (plus do-nothing): the
    superposed summary against (a) a linear solve of the treated profile (``contact_loss=False``: measures
    the rounding of the superposition itself) and (b) the env's full solve (``contact_loss=True``: equal
    where contact is kept). Returns the largest relative errors of the reward-relevant values and of the
    reward, split by whether contact is kept. The solves of one scenario run in
    :func:`tbi_env.simulate_batch` calls on ``n_threads`` threads (None: the machine's cores; the results
    do not depend on it).
    """
    from agents.evaluation import make_eval_env
    from tbi_env import simulate_batch

    env = make_eval_env(env_kwargs)
    rng = np.random.default_rng(seed)
    keys = ("carbody_acceleration_max", "unloading_ratio_max", "contact_force_min")
    err_lin = dict.fromkeys(keys, 0.0)
    err_full_kept = dict.fromkeys(keys, 0.0)
    rew_kept, rew_lost = 0.0, []
    n_kept = n_lost = 0
    t0 = time.perf_counter()
    try:
        u = env.unwrapped
        for k in scenarios:
            env.reset(options={"scenario": int(k), "split": split})
            br = band_responses(env, keep_histories=True, n_threads=n_threads)
            acts = np.vstack(
                [
                    np.zeros(u.n_bands, dtype=np.int64),
                    rng.integers(0, n_choices_of(env), size=(n_actions, u.n_bands)),
                ]
            )
            kw = _passage_kwargs(env)
            profs = [_passage_profile(u, a) for a in acts]
            # the linear and the full solve of every action: independent passages, one batch
            passages = [{"irregularity": p, "contact_loss": loss} for loss in (False, True) for p in profs]
            runs = simulate_batch(passages, n_threads=n_threads, errors="raise", **kw)
            for j, a in enumerate(acts):
                s_sup = superposed_summary(br, a)
                s_lin = runs[j].summary()
                s_full = runs[len(acts) + j].summary()
                for key in keys:
                    den = max(abs(s_lin[key]), 1e-12)
                    err_lin[key] = max(err_lin[key], abs(s_sup[key] - s_lin[key]) / den)
                r_sup = u.reward_from_summary(s_sup, a)[0]
                r_full = u.reward_from_summary(s_full, a)[0]
                if not s_full["contact_lost"]:
                    n_kept += 1
                    for key in keys:
                        den = max(abs(s_full[key]), 1e-12)
                        err_full_kept[key] = max(err_full_kept[key], abs(s_sup[key] - s_full[key]) / den)
                    rew_kept = max(rew_kept, abs(r_sup - r_full))
                else:
                    n_lost += 1
                    rew_lost.append(r_sup - r_full)
    finally:
        env.close()
    return {
        "env_kwargs": dict(env_kwargs or {}),
        "scenarios": [int(k) for k in scenarios],
        "split": split,
        "actions_per_scenario": int(n_actions) + 1,
        "superposed_vs_linear_solve_max_rel_error": err_lin,
        "contact_kept": {
            "n": n_kept,
            "superposed_vs_full_solve_max_rel_error": err_full_kept,
            "reward_max_abs_error": rew_kept,
        },
        "contact_lost": {
            "n": n_lost,
            "reward_error_superposed_minus_full": {
                "min": float(np.min(rew_lost)) if rew_lost else None,
                "max": float(np.max(rew_lost)) if rew_lost else None,
            },
        },
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m agents.oracle",
        description="How exact is the oracle's superposition? (superposed vs full solves)",
    )
    p.add_argument("--check", action="store_true", help="run the superposition check (the only action)")
    p.add_argument("--env-kwargs", type=json.loads, default=None, help="JSON dict of env kwargs")
    p.add_argument("--scenarios", type=int, default=3, help="validation scenarios 0 .. N-1")
    p.add_argument("--actions", type=int, default=8, help="random actions per scenario (plus do-nothing)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if not args.check:
        p.print_help()
        return 2
    from agents.evaluation import set_single_thread

    set_single_thread()
    out = superposition_check(
        args.env_kwargs, scenarios=range(args.scenarios), n_actions=args.actions, seed=args.seed
    )
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
