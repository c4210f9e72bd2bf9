"""Observation-only baselines fitted on a full-feedback dataset (:mod:`agents.full_feedback`), no solves.

A full-feedback dataset holds, for every scenario, the observation and the reward of *every* action. That
is a contextual bandit with full feedback, and several policies can be fitted on it by table lookup:

- :func:`best_constant_action` — the single action with the largest mean reward over the scenarios
  (:class:`ConstantActionPolicy`);
- :func:`fit_reward_model` — regression-greedy: a ridge regression of each candidate action's reward on
  features of the observation (closed form, one penalty for all candidates chosen by K-fold
  cross-validation) and the argmax over the candidates (:class:`RewardModelPolicy`);
- :func:`tune_threshold` — the :class:`~agents.baselines.ThresholdPolicy` family (a limit and a method
  per band, a speed exponent) tuned by coordinate ascent on the dataset's rewards;
- :func:`reduced_action_set` — the actions that are best (within ``tol``) in at least one scenario (among
  the known rewards, in :func:`fit_all`): the dominated actions removed (train on them with
  :class:`tbi_env.envs.wrappers.DiscreteActions`);
- :func:`observation_limited_reference` — the K-fold **out-of-fold** mean reward of each fitted policy and
  of the best of them, beside the in-dataset oracle mean: a second, attainable anchor.

Which reward is used
--------------------
:func:`reward_table`: the known reward where there is one (the full nonlinear solve where
``full_solved``, the superposed reward where ``exact``), and elsewhere the oracle's linear *estimate*
(contact lost: unloading ratio 1 and an estimated lift; see :mod:`agents.full_feedback`), **capped at the
scenario's best known reward** (``unknown="cap"``, the default). The cap matters: in scenarios where the
oracle's search stopped at its cap of full solves (``proven`` False) the estimates of the unsolved
contact-losing actions are often far above any known reward (on 30 train scenarios of the small model: in 8
of them), and a policy fitted on the raw estimates (``unknown="estimate"``) picks them and "beats" the
oracle on paper. Capped, no entry is above the best known reward of its scenario, so no fitted policy's
table mean exceeds the in-dataset oracle mean; the estimates stay optimistic, so the fitted means are
still upper estimates. Every report states the fraction of looked-up entries that were known
(``known_fraction``). Scenarios whose linear screening failed (``fallback``) or that hold a non-finite
reward are left out (``n_scenarios_used`` in the report).

The observation-limited reference
---------------------------------
The oracle sees the true irregularity; an observation-only policy sees the measured band RMS and the speed.
The out-of-fold mean reward of the best fitted policy is an *estimate from the dataset* (table lookups on
held-out scenarios, with the estimate entries above) of what an observation-only policy attains; a
learned policy (PPO) evaluated on the same split can be compared with it as well as with the oracle. It is
not an upper bound for observation-only policies (a richer policy class can do better) and, picking the
best of several fitted policies, it is slightly optimistic.

Serialisation
-------------
:func:`policy_to_json` / :func:`save_policy` write a policy as JSON (format ``"tbi-env fitted policy"``,
the observation layout, the parameters, the dataset's sha256); :func:`load_policy` reads it back into a
:class:`~agents.baselines.Policy`. The benchmark evaluates them with ``python -m agents.benchmark --fitted
POLICY.json ...``; or use :mod:`agents.evaluation` directly, e.g.
``evaluate_many({"ridge-greedy": (load_policy(path), range(2000))}, split="test", env_kwargs=...)``.

Command line::

    python -m agents.fitted data/full-feedback/train-0-499.npz --out runs/fitted
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines import ObservationLayout, Policy, ThresholdPolicy

__all__ = [
    "DEFAULT_LAMBDAS",
    "ConstantActionPolicy",
    "RewardModelPolicy",
    "best_constant_action",
    "fit_all",
    "fit_reward_model",
    "fit_ridge",
    "load_policy",
    "observation_features",
    "observation_limited_reference",
    "policy_from_json",
    "policy_to_json",
    "reduced_action_set",
    "reward_table",
    "save_policy",
    "tune_threshold",
]

FORMAT = "tbi-env fitted policy"
FORMAT_VERSION = 1

DEFAULT_LAMBDAS: tuple[float, ...] = tuple(float(x) for x in np.logspace(-4, 4, 17))
"""Ridge penalties tried by the cross-validation (on standardised features)."""


# --------------------------------------------------------------------------------------------------
# Table helpers
# --------------------------------------------------------------------------------------------------
def _table(rewards) -> np.ndarray:
    r = np.asarray(rewards, dtype=float)
    if r.ndim != 2 or r.shape[0] < 1 or r.shape[1] < 1:
        raise ValueError(f"rewards must have shape (n_scenarios >= 1, n_actions >= 1), got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("rewards must be finite (drop fallback scenarios first: usable_rows)")
    return r


UNKNOWN_RULES = ("cap", "estimate")
"""How :func:`reward_table` fills the entries that are neither exact nor fully solved."""


def reward_table(ds, *, unknown: str = "cap") -> np.ndarray:
    """(n_s, n_a) rewards of a dataset for fitting: the known reward where there is one, else the estimate,
    capped at the scenario's best known reward (``unknown="cap"``) or not (``"estimate"``); see the module
    docstring. Rows with a fallback or a non-finite reward come out as they are (:func:`usable_rows`)."""
    if unknown not in UNKNOWN_RULES:
        raise ValueError(f"unknown must be one of {UNKNOWN_RULES}, got {unknown!r}")
    r = np.asarray(ds.rewards, dtype=float).copy()
    if unknown == "estimate":
        return r
    known = np.asarray(ds.known, dtype=bool)
    with np.errstate(invalid="ignore"):
        best = np.where(known, r, -np.inf).max(axis=1, keepdims=True)
        return np.where(known, r, np.minimum(r, best))


def usable_rows(ds) -> np.ndarray:
    """Rows of a :class:`~agents.full_feedback.FullFeedbackDataset` without fallback, every reward finite."""
    return np.flatnonzero(~np.asarray(ds.fallback, dtype=bool) & np.all(np.isfinite(ds.rewards), axis=1))


def _action_rows(policy: Policy, obs: np.ndarray, n_choices: int) -> np.ndarray:
    from agents.full_feedback import action_index

    acts, _ = policy.predict(np.asarray(obs, dtype=np.float32))
    return action_index(np.atleast_2d(acts), n_choices)


def _lookup(rewards: np.ndarray, rows: np.ndarray) -> np.ndarray:
    return rewards[np.arange(rewards.shape[0]), rows]


def best_constant_action(rewards) -> tuple[int, np.ndarray]:
    """``(index, mean)``: the action with the largest mean reward over the scenarios (the first on a tie)
    and every action's mean reward (n_a,).

    Parameters
    ----------
    rewards : array_like
        (n_s, n_a) reward table (finite).
    """
    r = _table(rewards)
    mean = r.mean(axis=0)
    return int(np.argmax(mean)), mean


def reduced_action_set(
    rewards, *, tol: float = 0.0, always: Sequence[int] = (0,), eligible=None
) -> np.ndarray:
    """Indices (sorted) of the actions within ``tol`` of the best in at least one scenario, plus ``always``
    (default: row 0, the all-leave action): the dominated actions removed.

    Parameters
    ----------
    rewards : array_like
        (n_s, n_a) reward table (finite).
    tol : float
        Tolerance [-], >= 0 (0: only the best of each scenario, ties included).
    always : sequence of int
        Rows kept in any case.
    eligible : array_like, optional
        (n_s, n_a) bool: only these entries count (the best is the best eligible one; a scenario without
        one counts for nothing); :func:`fit_all` passes the known ones.
    """
    r = _table(rewards)
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    ok = np.ones(r.shape, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    if ok.shape != r.shape:
        raise ValueError(f"eligible must have the shape of rewards {r.shape}, got {ok.shape}")
    masked = np.where(ok, r, -np.inf)
    best = masked.max(axis=1, keepdims=True)
    keep = np.any(ok & (masked >= best - float(tol)), axis=0)
    for i in always:
        if not 0 <= int(i) < r.shape[1]:
            raise ValueError(f"always: row {i} outside 0..{r.shape[1] - 1}")
        keep[int(i)] = True
    return np.flatnonzero(keep)


# --------------------------------------------------------------------------------------------------
# Policies
# --------------------------------------------------------------------------------------------------
class ConstantActionPolicy(Policy):
    """The same action in every state (the best constant action of a dataset).

    Parameters
    ----------
    layout : ObservationLayout
    action : sequence of int
        (n_bands,) action codes.
    name : str
    """

    name = "best-constant"

    def __init__(self, layout: ObservationLayout, action, *, name: str = "best-constant"):
        super().__init__(layout)
        a = np.asarray(action, dtype=np.int64)
        if a.shape != (layout.n_bands,) or a.min() < 0 or a.max() >= layout.n_choices:
            got = np.asarray(action).tolist()
            raise ValueError(f"action must be {layout.n_bands} codes in 0..{layout.n_choices - 1}, got {got}")
        self.action = a
        self.name = str(name)

    def _act(self, obs):
        return np.broadcast_to(self.action, (obs.shape[0], self.layout.n_bands)).copy()

    def describe(self):
        return {"name": self.name, "action": [int(x) for x in self.action]}


def observation_features(obs) -> np.ndarray:
    """Features of the reward model: ``[o, o**2]`` of every observation entry, shape (n, 2 n_obs)."""
    o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    return np.concatenate([o, o * o], axis=1)


class RewardModelPolicy(Policy):
    """Regression-greedy: the candidate action with the largest predicted reward.

    ``predicted[j] = intercept[j] + ((features(obs) - mean) / scale) @ coef[:, j]`` with
    :func:`observation_features`; the first candidate on a tie.

    Parameters
    ----------
    layout : ObservationLayout
    candidates : array_like
        (m, n_bands) candidate actions.
    coef : array_like
        (n_features, m) coefficients on the standardised features.
    intercept : array_like
        (m,).
    mean, scale : array_like
        (n_features,) standardisation of the features.
    lam : float
        The ridge penalty used (for the record).
    name : str
    """

    name = "ridge-greedy"

    def __init__(self, layout, candidates, coef, intercept, mean, scale, *, lam: float, name="ridge-greedy"):
        super().__init__(layout)
        c = np.asarray(candidates, dtype=np.int64)
        if c.ndim != 2 or c.shape[1] != layout.n_bands or c.shape[0] < 1:
            raise ValueError(f"candidates must have shape (m >= 1, {layout.n_bands}), got {c.shape}")
        if c.min() < 0 or c.max() >= layout.n_choices:
            raise ValueError(f"candidates: action codes must be in 0..{layout.n_choices - 1}")
        nf = 2 * layout.n_obs
        w = np.asarray(coef, dtype=float)
        b = np.asarray(intercept, dtype=float)
        mu = np.asarray(mean, dtype=float)
        sd = np.asarray(scale, dtype=float)
        if w.shape != (nf, c.shape[0]) or b.shape != (c.shape[0],) or mu.shape != (nf,) or sd.shape != (nf,):
            raise ValueError(
                f"coef {w.shape}, intercept {b.shape}, mean {mu.shape}, scale {sd.shape} do not fit "
                f"{c.shape[0]} candidates and {nf} features"
            )
        if np.any(sd <= 0) or not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise ValueError("scale must be > 0 and coef, intercept finite")
        self.candidates, self.coef, self.intercept, self.mean, self.scale = c, w, b, mu, sd
        self.lam = float(lam)
        self.name = str(name)

    def predicted_rewards(self, obs) -> np.ndarray:
        """(n, m) predicted reward of every candidate."""
        x = (observation_features(obs) - self.mean) / self.scale
        return self.intercept + x @ self.coef

    def _act(self, obs):
        return self.candidates[np.argmax(self.predicted_rewards(obs), axis=1)]

    def describe(self):
        import hashlib

        h = hashlib.sha256()
        for a in (self.candidates, self.coef, self.intercept, self.mean, self.scale):
            h.update(np.ascontiguousarray(a).tobytes())
        return {
            "name": self.name,
            "n_candidates": int(self.candidates.shape[0]),
            "lambda": self.lam,
            "parameters_sha256": h.hexdigest()[:16],  # what defines its actions (for journals)
        }


# --------------------------------------------------------------------------------------------------
# Ridge regression
# --------------------------------------------------------------------------------------------------
def _folds(n: int, n_folds: int, seed: int) -> list[np.ndarray]:
    if isinstance(n_folds, bool) or not isinstance(n_folds, int) or not 2 <= n_folds <= n:
        raise ValueError(f"n_folds must be an integer in 2..{n} (the scenarios), got {n_folds!r}")
    perm = np.random.default_rng(seed).permutation(n)
    return [np.sort(f) for f in np.array_split(perm, n_folds)]


def _ridge_path(X: np.ndarray, Y: np.ndarray, lambdas: Sequence[float]):
    """Standardise X, centre Y; coefficients for every penalty (SVD, closed form)."""
    mu = X.mean(axis=0)
    sd = X.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    Xs = (X - mu) / sd
    ym = Y.mean(axis=0)
    U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
    UtY = U.T @ (Y - ym)
    coefs = [Vt.T @ ((s / (s * s + lam))[:, None] * UtY) for lam in lambdas]
    return mu, sd, ym, coefs


def fit_ridge(X, Y, *, lambdas: Sequence[float] = DEFAULT_LAMBDAS, n_folds: int = 5, seed: int = 0):
    """Multi-output ridge regression with one penalty chosen by K-fold cross-validation.

    Parameters
    ----------
    X : array_like
        (n, p) features (standardised inside; a constant column gets scale 1).
    Y : array_like
        (n, m) targets.
    lambdas : sequence of float
        Penalties (> 0) tried; the one with the least out-of-fold mean squared error over all targets wins
        (the larger one on a tie).
    n_folds : int
        Folds (2 .. n).
    seed : int
        Seed of the fold assignment.

    Returns
    -------
    dict
        ``coef`` (p, m), ``intercept`` (m,), ``mean`` (p,), ``scale`` (p,), ``lam``, ``cv_mse`` (per
        penalty).
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or Y.ndim != 2 or X.shape[0] != Y.shape[0]:
        raise ValueError(f"X (n, p) and Y (n, m) need the same n, got {X.shape} and {Y.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise ValueError("X and Y must be finite")
    lams = [float(x) for x in lambdas]
    if not lams or any(not (math.isfinite(x) and x > 0) for x in lams):
        raise ValueError(f"lambdas must be finite numbers > 0, got {list(lambdas)!r}")
    folds = _folds(X.shape[0], n_folds, seed)
    sse = np.zeros(len(lams))
    for f in folds:
        tr = np.setdiff1d(np.arange(X.shape[0]), f)
        mu, sd, ym, coefs = _ridge_path(X[tr], Y[tr], lams)
        Xt = (X[f] - mu) / sd
        for j, w in enumerate(coefs):
            sse[j] += float(np.sum((ym + Xt @ w - Y[f]) ** 2))
    mse = sse / Y.size
    j = int(np.flatnonzero(mse <= mse.min())[-1])
    mu, sd, ym, coefs = _ridge_path(X, Y, [lams[j]])
    return {
        "coef": coefs[0],
        "intercept": ym,
        "mean": mu,
        "scale": sd,
        "lam": lams[j],
        "cv_mse": mse.tolist(),
    }


def _candidates(rewards: np.ndarray, max_candidates: int, known=None) -> np.ndarray:
    """The reward model's candidates: the best action of each scenario, by how often it is best (then by
    mean reward), at most ``max_candidates``, the best constant action always among them."""
    if isinstance(max_candidates, bool) or not isinstance(max_candidates, int) or max_candidates < 1:
        raise ValueError(f"max_candidates must be an integer >= 1, got {max_candidates!r}")
    # the best known action of each scenario (every entry counts without ``known``)
    masked = rewards if known is None else np.where(np.asarray(known, dtype=bool), rewards, -np.inf)
    ok = np.isfinite(masked.max(axis=1))
    best = np.argmax(masked[ok], axis=1)
    wins = np.bincount(best, minlength=rewards.shape[1])
    mean = rewards.mean(axis=0)
    won = np.flatnonzero(wins > 0)
    order = won[np.lexsort((-mean[won], -wins[won]))]  # most wins first, then the larger mean
    const = int(np.argmax(mean))
    chosen = [int(i) for i in order[:max_candidates]]
    if const not in chosen:
        chosen = chosen[: max_candidates - 1] + [const]
    return np.array(sorted(chosen), dtype=np.int64)


def fit_reward_model(
    layout: ObservationLayout,
    obs,
    rewards,
    actions,
    *,
    candidates: Sequence[int] | None = None,
    max_candidates: int = 32,
    lambdas: Sequence[float] = DEFAULT_LAMBDAS,
    n_folds: int = 5,
    seed: int = 0,
    name: str = "ridge-greedy",
    known=None,
) -> RewardModelPolicy:
    """Regression-greedy policy: a ridge model of each candidate's reward, the argmax over candidates.

    Parameters
    ----------
    layout : ObservationLayout
    obs : array_like
        (n_s, n_obs) observations.
    rewards : array_like
        (n_s, n_a) reward table.
    actions : array_like
        (n_a, n_bands) the actions of the table's columns.
    candidates : sequence of int, optional
        Columns to choose from; default: the actions that are best in at least one scenario (best among the
        ``known`` entries when given), the most frequently best first, at most ``max_candidates``, plus the
        best constant action.
    lambdas, n_folds, seed
        As :func:`fit_ridge` (one penalty for all candidates).
    """
    r = _table(rewards)
    o = np.asarray(obs, dtype=np.float32)
    acts = np.asarray(actions, dtype=np.int64)
    if o.shape != (r.shape[0], layout.n_obs) or acts.shape != (r.shape[1], layout.n_bands):
        raise ValueError(
            f"obs {o.shape} and actions {acts.shape} do not fit rewards {r.shape} and the layout "
            f"({layout.n_obs} observations, {layout.n_bands} bands)"
        )
    if candidates is None:
        cand = _candidates(r, max_candidates, known)
    else:
        cand = np.asarray(candidates, dtype=np.int64)
    if cand.ndim != 1 or cand.size < 1 or cand.min() < 0 or cand.max() >= r.shape[1]:
        raise ValueError(f"candidates must be column indices in 0..{r.shape[1] - 1}")
    fit = fit_ridge(observation_features(o), r[:, cand], lambdas=lambdas, n_folds=n_folds, seed=seed)
    return RewardModelPolicy(
        layout,
        acts[cand],
        fit["coef"],
        fit["intercept"],
        fit["mean"],
        fit["scale"],
        lam=fit["lam"],
        name=name,
    )


# --------------------------------------------------------------------------------------------------
# Threshold rule by lookup
# --------------------------------------------------------------------------------------------------
def tune_threshold(
    layout: ObservationLayout,
    obs,
    rewards,
    *,
    speed_exponents: Sequence[float] = (0.0, 0.7, 1.5),
    n_levels: int = 32,
    max_sweeps: int = 20,
    speed_ref_kmh: float = 300.0,
    name: str = "threshold-fitted",
) -> ThresholdPolicy:
    """The :class:`~agents.baselines.ThresholdPolicy` with the largest mean table reward, by coordinate
    ascent over the bands (no solves).

    For each speed exponent: start from do-nothing; for band after band, try every (method, limit) — the
    limits are ``n_levels`` quantiles of the band's speed-scaled RMS over the scenarios, plus "never"
    (``inf``) — with the other bands fixed, and keep the best (a strict improvement only); sweep until no
    band changes (at most ``max_sweeps``). The actions are looked up in the table (columns in
    :func:`agents.oracle.all_actions` order). The best exponent's policy is returned.

    Parameters
    ----------
    layout : ObservationLayout
    obs : array_like
        (n_s, n_obs) observations.
    rewards : array_like
        (n_s, n_choices**n_bands) reward table, every action's column.
    speed_exponents : sequence of float
        Exponents (>= 0) of the speed dependence ``(speed_ref_kmh / V) ** p`` tried.
    n_levels : int
        Limit quantiles per band (>= 1).
    """
    r = _table(rewards)
    nb, k = layout.n_bands, layout.n_choices
    if r.shape[1] != k**nb:
        raise ValueError(f"rewards needs {k**nb} columns (every action), got {r.shape[1]}")
    o = np.asarray(obs, dtype=np.float32)
    if o.shape != (r.shape[0], layout.n_obs):
        raise ValueError(f"obs must have shape ({r.shape[0]}, {layout.n_obs}), got {o.shape}")
    if isinstance(n_levels, bool) or not isinstance(n_levels, int) or n_levels < 1:
        raise ValueError(f"n_levels must be an integer >= 1, got {n_levels!r}")
    exps = [float(p) for p in speed_exponents]
    if not exps or any(not (math.isfinite(p) and p >= 0) for p in exps):
        raise ValueError(f"speed_exponents must be finite numbers >= 0, got {list(speed_exponents)!r}")
    n = r.shape[0]
    rms = layout.band_rms_mm(o)  # (n, nb), as ThresholdPolicy reads it
    speed = layout.speed_kmh(o)
    w = k ** np.arange(nb)[::-1]
    codes = layout.method_codes
    best_overall = None
    for p in exps:
        if speed is None or p == 0.0:
            fv = np.ones(n)
        else:
            fv = (float(speed_ref_kmh) / np.clip(np.asarray(speed, dtype=float), 1.0, None)) ** p
        options = []  # per band: list of (limit, method, treat mask)
        for b in range(nb):
            z = rms[:, b] / fv
            lv = np.unique(np.quantile(z, np.linspace(0.0, 1.0, n_levels + 1)[:-1]))
            lv = lv[lv > 0]
            lim = np.r_[lv, z[z > 0].min() * 0.5] if np.any(z > 0) else lv
            opts = [(math.inf, codes[0], np.zeros(n, dtype=bool))]
            for L in np.unique(lim):
                treat = rms[:, b] > float(L) * fv  # the policy's test: rms > limit * (v_ref / v) ** p
                for m in codes:
                    opts.append((float(L), int(m), treat))
            options.append(opts)
        choice = [0] * nb
        contrib = np.zeros((nb, n), dtype=np.int64)
        rows = np.arange(n)
        idx = contrib.sum(axis=0)
        value = float(r[rows, idx].mean())
        for _ in range(int(max_sweeps)):
            changed = False
            for b in range(nb):
                rest = idx - contrib[b]
                vals = np.array([r[rows, rest + t * (m * w[b])].mean() for _, m, t in options[b]])
                j = int(np.argmax(vals))
                if vals[j] > value + 1e-12 and j != choice[b]:
                    choice[b], value, changed = j, float(vals[j]), True
                    _, m, t = options[b][j]
                    contrib[b] = t * (m * w[b])
                    idx = rest + contrib[b]
            if not changed:
                break
        if best_overall is None or value > best_overall[0] + 1e-12:
            best_overall = (value, p, [options[b][choice[b]][:2] for b in range(nb)])
    _, p, chosen = best_overall
    return ThresholdPolicy(
        layout,
        [c[0] for c in chosen],
        [c[1] for c in chosen],
        speed_ref_kmh=float(speed_ref_kmh),
        speed_exponent=p,
        name=name,
    )


# --------------------------------------------------------------------------------------------------
# Everything on a dataset
# --------------------------------------------------------------------------------------------------
Fitter = Callable[..., Policy]  # fitter(obs, rewards, known) -> Policy


def _fitters(layout: ObservationLayout, actions: np.ndarray, *, seed: int = 0, **kw) -> dict[str, Fitter]:
    def const(o, r, known=None):
        return ConstantActionPolicy(layout, actions[best_constant_action(r)[0]])

    def ridge(o, r, known=None):  # the penalty by 5-fold cross-validation (fewer folds on fewer scenarios)
        return fit_reward_model(layout, o, r, actions, seed=seed, n_folds=min(5, len(o)), known=known, **kw)

    def thr(o, r, known=None):
        return tune_threshold(layout, o, r)

    return {"best-constant": const, "ridge-greedy": ridge, "threshold-fitted": thr}


def observation_limited_reference(
    layout: ObservationLayout,
    obs,
    rewards,
    actions,
    *,
    known=None,
    n_folds: int = 5,
    seed: int = 0,
    fitters: Mapping[str, Fitter] | None = None,
) -> dict[str, Any]:
    """K-fold out-of-fold mean table reward of each fitted policy and of the best of them.

    Each fold's scenarios are scored by the policies fitted on the other folds (table lookup). Returns
    ``{"n_folds", "out_of_fold_mean": {name: mean}, "best": name, "best_mean": mean,
    "known_fraction": {name: fraction of looked-up entries that are known}}`` (``known``: (n_s, n_a)
    bool, optional). An estimate from the dataset, see the module docstring.
    """
    r = _table(rewards)
    o = np.asarray(obs, dtype=np.float32)
    acts = np.asarray(actions, dtype=np.int64)
    fits = dict(fitters) if fitters is not None else _fitters(layout, acts, seed=seed)
    folds = _folds(r.shape[0], n_folds, seed)
    got = {name: np.empty(r.shape[0]) for name in fits}
    known_hits = dict.fromkeys(fits, 0)
    for f in folds:
        tr = np.setdiff1d(np.arange(r.shape[0]), f)
        for name, fit in fits.items():
            pol = fit(o[tr], r[tr], None if known is None else np.asarray(known)[tr])
            rows = _action_rows(pol, o[f], layout.n_choices)
            got[name][f] = r[f, rows]
            if known is not None:
                known_hits[name] += int(np.asarray(known)[f, rows].sum())
    means = {name: float(v.mean()) for name, v in got.items()}
    best = max(means, key=lambda n_: means[n_])
    out: dict[str, Any] = {"n_folds": int(n_folds), "out_of_fold_mean": means, "best": best}
    out["best_mean"] = means[best]
    if known is not None:
        out["known_fraction"] = {name: known_hits[name] / r.shape[0] for name in fits}
    return out


def data_curve(
    layout: ObservationLayout,
    obs,
    rewards,
    actions,
    *,
    sizes: Sequence[int],
    known=None,
    held_out: float = 0.2,
    seed: int = 0,
    fitters: Mapping[str, Fitter] | None = None,
) -> dict[str, Any]:
    """Mean table reward of each fitted policy on a held-out part against the number of training scenarios.

    Answers whether a fitted baseline (and so the observation-limited reference) is still limited by the
    size of the dataset. The first ``round(held_out * n_s)`` scenarios of
    ``numpy.random.default_rng(seed).permutation(n_s)`` are held out; the policies are fitted on the first
    ``n`` of the rest (nested subsets, one per entry of ``sizes``) and scored on the held-out scenarios by
    table lookup.

    Parameters
    ----------
    layout, obs, rewards, actions
        As in :func:`observation_limited_reference`: ``obs`` (n_s, n_obs), ``rewards`` (n_s, n_a) [-],
        ``actions`` (n_a, n_bands).
    sizes : sequence of int
        Training-set sizes, increasing, each in 2 .. the scenarios not held out.
    known : (n_s, n_a) bool array, optional
        Which table entries are known (passed to the fitters).
    held_out : float
        Fraction of the scenarios held out, in (0, 1) [-].
    seed : int
        Seed of the permutation (and of the fitters' folds).

    Returns
    -------
    dict
        ``{"held_out": n_h, "sizes": [...], "mean": {name: [mean per size]}, "do_nothing_mean",
        "oracle_mean_best_known"}`` (the last two on the held-out scenarios; the oracle's is the best
        *known* reward of each scenario where ``known`` is given).

    Examples
    --------
    A constant action fitted on the training scenarios scores the held-out mean of their best column:

        >>> import numpy as np
        >>> from agents.fitted import ConstantActionPolicy, ObservationLayout, data_curve
        >>> lay = ObservationLayout(bands=((1.0, 5.0),), n_obs=2, rms_index=(0,), rms_scale_mm=(1.0,),
        ...                         speed_index=1, speed_scale_kmh=100.0, speed_offset_kmh=300.0)
        >>> acts = np.array([[0], [1], [2]])
        >>> rng = np.random.default_rng(0)
        >>> obs = rng.normal(size=(50, 2)).astype(np.float32)
        >>> r = rng.normal(size=(50, 3))
        >>> const = {"c": lambda o, rr, k=None: ConstantActionPolicy(lay, acts[int(np.argmax(rr.mean(0)))])}
        >>> cur = data_curve(lay, obs, r, acts, sizes=[40], fitters=const)
        >>> cur["held_out"], cur["sizes"]
        (10, [40])
        >>> perm = np.random.default_rng(0).permutation(50)
        >>> test, pool = perm[:10], perm[10:]
        >>> bool(cur["mean"]["c"][0] == r[test, np.argmax(r[pool].mean(0))].mean())
        True
    """
    r = _table(rewards)
    o = np.asarray(obs, dtype=np.float32)
    acts = np.asarray(actions, dtype=np.int64)
    n_s = r.shape[0]
    if isinstance(held_out, bool) or not isinstance(held_out, (int, float)) or not 0.0 < held_out < 1.0:
        raise ValueError(f"held_out must be a fraction in (0, 1), got {held_out!r}")
    n_h = int(round(held_out * n_s))
    n_pool = n_s - n_h
    if n_h < 1 or n_pool < 2:
        raise ValueError(
            f"held_out={held_out} of {n_s} scenarios leaves {n_h} held out and {n_pool} to fit on"
        )
    sz = list(sizes)
    if not sz or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) for n in sz):
        raise ValueError(f"sizes must be a non-empty list of integers, got {sizes!r}")
    sz = [int(n) for n in sz]
    if any(b <= a for a, b in zip(sz, sz[1:], strict=False)) or sz[0] < 2 or sz[-1] > n_pool:
        raise ValueError(f"sizes must increase within 2..{n_pool} (the scenarios not held out), got {sz}")
    perm = np.random.default_rng(seed).permutation(n_s)
    test, pool = perm[:n_h], perm[n_h:]
    kn = None if known is None else np.asarray(known, dtype=bool)
    fits = dict(fitters) if fitters is not None else _fitters(layout, acts, seed=seed)
    means: dict[str, list[float]] = {name: [] for name in fits}
    for n in sz:
        tr = pool[:n]
        for name, fit in fits.items():
            pol = fit(o[tr], r[tr], None if kn is None else kn[tr])
            rows = _action_rows(pol, o[test], layout.n_choices)
            means[name].append(float(r[test, rows].mean()))
    leave = _do_nothing_row(acts)
    return {
        "held_out": n_h,
        "sizes": sz,
        "mean": means,
        "do_nothing_mean": float(r[test, leave].mean()),
        "oracle_mean_best_known": float(_best_known(r[test], None if kn is None else kn[test]).mean()),
    }


def _do_nothing_row(actions: np.ndarray) -> int:
    """Row of the all-zero action (do nothing) in ``actions`` (n_a, n_bands)."""
    return int(np.flatnonzero(~actions.any(axis=1))[0])


def _best_known(r: np.ndarray, known: np.ndarray | None) -> np.ndarray:
    """(n_s,) the best reward of each scenario among its known entries (all of them if ``known`` is None)."""
    return (r if known is None else np.where(known, r, -np.inf)).max(axis=1)


def fit_all(
    ds, layout: ObservationLayout, *, n_folds: int = 5, seed: int = 0, tol: float = 0.0, unknown: str = "cap"
):
    """Fit every baseline on a dataset; returns ``(policies, report)``.

    The table is :func:`reward_table` with ``unknown`` (default ``"cap"``).

    ``policies``: ``best-constant``, ``ridge-greedy``, ``threshold-fitted`` fitted on all usable
    scenarios. ``report``: their in-sample mean table rewards, the do-nothing mean, the in-dataset oracle
    mean (the best *known* reward of each scenario), the out-of-fold reference
    (:func:`observation_limited_reference`), the reduced action set, and the known fractions.
    """
    rows = usable_rows(ds)
    if rows.size < max(2, n_folds):
        raise ValueError(f"the dataset has {rows.size} usable scenarios; need at least {max(2, n_folds)}")
    r = reward_table(ds, unknown=unknown)[rows]
    o = np.asarray(ds.obs)[rows]
    known = np.asarray(ds.known)[rows]
    acts = np.asarray(ds.actions, dtype=np.int64)
    pols = {name: fit(o, r, known) for name, fit in _fitters(layout, acts, seed=seed).items()}
    in_sample, known_in = {}, {}
    for name, pol in pols.items():
        a = _action_rows(pol, o, layout.n_choices)
        in_sample[name] = float(_lookup(r, a).mean())
        known_in[name] = float(_lookup(known, a).mean())
    leave = _do_nothing_row(acts)
    oracle_known = _best_known(r, known)
    reduced = reduced_action_set(r, tol=tol, always=(leave,), eligible=known)
    report = {
        "dataset_sha256": ds.meta.get("sha256"),
        "split": ds.split,
        "n_scenarios_used": int(rows.size),
        "n_scenarios_left_out": int(ds.n_scenarios - rows.size),
        "unknown_rewards": unknown,
        "known_fraction_table": float(known.mean()),
        "in_sample_mean": in_sample,
        "in_sample_known_fraction": known_in,
        "do_nothing_mean": float(r[:, leave].mean()),
        "oracle_mean_best_known": float(oracle_known.mean()),
        "observation_limited_reference": observation_limited_reference(
            layout, o, r, acts, known=known, n_folds=n_folds, seed=seed
        ),
        "reduced_action_set": {
            "tol": float(tol),
            "n": int(reduced.size),
            "indices": [int(i) for i in reduced],
            "actions": [[int(x) for x in acts[i]] for i in reduced],
        },
        "best_constant_action": [int(x) for x in pols["best-constant"].action],
        "ridge_lambda": pols["ridge-greedy"].lam,
        "threshold": pols["threshold-fitted"].describe(),
    }
    return pols, report


# --------------------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------------------
def layout_to_json(layout: ObservationLayout) -> dict:
    return {
        "bands": [list(b) for b in layout.bands],
        "n_obs": layout.n_obs,
        "rms_index": list(layout.rms_index),
        "rms_scale_mm": list(layout.rms_scale_mm),
        "rms_offset_mm": list(layout.rms_offset_mm),
        "speed_index": layout.speed_index,
        "speed_scale_kmh": layout.speed_scale_kmh,
        "speed_offset_kmh": layout.speed_offset_kmh,
        "methods": list(layout.methods),
    }


def layout_from_json(d: Mapping[str, Any]) -> ObservationLayout:
    return ObservationLayout(
        bands=tuple((float(a), float(b)) for a, b in d["bands"]),
        n_obs=int(d["n_obs"]),
        rms_index=tuple(int(i) for i in d["rms_index"]),
        rms_scale_mm=tuple(float(x) for x in d["rms_scale_mm"]),
        rms_offset_mm=tuple(float(x) for x in d["rms_offset_mm"]),
        speed_index=None if d["speed_index"] is None else int(d["speed_index"]),
        speed_scale_kmh=float(d["speed_scale_kmh"]),
        speed_offset_kmh=float(d["speed_offset_kmh"]),
        methods=tuple(d["methods"]),
    )


def _floats(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def policy_to_json(policy: Policy, *, dataset: Mapping[str, Any] | None = None) -> dict:
    """A fitted policy as a JSON object (floats exact: ``repr`` round-trips); ``dataset`` (e.g. the
    dataset sidecar's ``sha256``, ``split``, ``scenarios``) is recorded with it."""
    head = {"format": FORMAT, "format_version": FORMAT_VERSION, "layout": layout_to_json(policy.layout)}
    head["dataset"] = dict(dataset or {})
    if isinstance(policy, ConstantActionPolicy):
        body = {"type": "constant", "name": policy.name, "action": [int(x) for x in policy.action]}
    elif isinstance(policy, RewardModelPolicy):
        body = {
            "type": "ridge-greedy",
            "name": policy.name,
            "features": "obs, obs**2",
            "candidates": policy.candidates.tolist(),
            "coef": _floats(policy.coef),
            "intercept": _floats(policy.intercept),
            "mean": _floats(policy.mean),
            "scale": _floats(policy.scale),
            "lambda": policy.lam,
        }
    elif isinstance(policy, ThresholdPolicy):
        body = {
            "type": "threshold",
            "name": policy.name,
            "limits_mm": [None if math.isinf(x) else float(x) for x in policy.limits_mm],
            "methods": [int(m) for m in policy.methods],
            "scale": _floats(policy.scale),
            "speed_ref_kmh": policy.speed_ref_kmh,
            "speed_exponent": policy.speed_exponent,
        }
    else:
        raise TypeError(f"cannot serialise a {type(policy).__name__} (fitted policies only)")
    return {**head, **body}


def policy_from_json(d: Mapping[str, Any]) -> Policy:
    """The policy of :func:`policy_to_json`."""
    if not isinstance(d, Mapping) or d.get("format") != FORMAT:
        raise ValueError(f"not a fitted policy (format {FORMAT!r} expected)")
    if d.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"fitted policy format_version {d.get('format_version')!r} is not {FORMAT_VERSION}")
    layout = layout_from_json(d["layout"])
    t = d.get("type")
    if t == "constant":
        return ConstantActionPolicy(layout, d["action"], name=d["name"])
    if t == "ridge-greedy":
        return RewardModelPolicy(
            layout,
            d["candidates"],
            d["coef"],
            d["intercept"],
            d["mean"],
            d["scale"],
            lam=d["lambda"],
            name=d["name"],
        )
    if t == "threshold":
        return ThresholdPolicy(
            layout,
            [math.inf if x is None else float(x) for x in d["limits_mm"]],
            d["methods"],
            scale=d["scale"],
            speed_ref_kmh=d["speed_ref_kmh"],
            speed_exponent=d["speed_exponent"],
            name=d["name"],
        )
    raise ValueError(f"unknown fitted policy type {t!r}; valid: 'constant', 'ridge-greedy', 'threshold'")


def save_policy(policy: Policy, path, *, dataset: Mapping[str, Any] | None = None) -> Path:
    """Write :func:`policy_to_json` to ``path`` (atomically)."""
    from agents.model_files import atomic_write_text

    return atomic_write_text(path, json.dumps(policy_to_json(policy, dataset=dataset), indent=1) + "\n")


def load_policy(path) -> Policy:
    """Read a policy written by :func:`save_policy`."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"fitted policy {str(path)!r} cannot be read ({exc})") from None
    return policy_from_json(d)


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    """``python -m agents.fitted DATASET.npz --out DIR``: fit the baselines, write them and a report."""
    from agents.evaluation import make_eval_env
    from agents.full_feedback import load_dataset

    ap = argparse.ArgumentParser(
        prog="python -m agents.fitted",
        description="Fit the observation-only baselines on a full-feedback dataset (no solves).",
    )
    ap.add_argument("dataset", type=Path, help="the .npz of python -m agents.full_feedback")
    ap.add_argument("--out", type=Path, required=True, help="folder for the policies (JSON) and report.json")
    ap.add_argument("--folds", type=int, default=5, help="folds of the cross-validation (>= 2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    ap.add_argument("--tol", type=float, default=0.0, help="tolerance of the reduced action set [-]")
    ap.add_argument(
        "--unknown",
        choices=UNKNOWN_RULES,
        default="cap",
        help="rewards neither exact nor solved: the estimate capped at the scenario's best known reward "
        "(default) or the raw estimate",
    )
    ap.add_argument(
        "--curve",
        default=None,
        metavar="SIZES",
        help="also fit on nested subsets of these sizes (comma-separated, increasing) and score them on a "
        "held-out fifth of the scenarios: report.json's data_curve (is the reference limited by the data?)",
    )
    args = ap.parse_args(argv)
    try:
        sizes = None
        if args.curve is not None:
            try:
                sizes = [int(x) for x in args.curve.split(",") if x.strip()]
            except ValueError:
                raise ValueError(f"--curve must be comma-separated integers, got {args.curve!r}") from None
        if args.folds < 2:
            raise ValueError(f"--folds must be >= 2, got {args.folds}")
        if not (math.isfinite(args.tol) and args.tol >= 0):
            raise ValueError(f"--tol must be a finite number >= 0, got {args.tol}")
        if args.out.exists() and not args.out.is_dir():
            raise ValueError(f"--out: {str(args.out)!r} exists and is not a folder")
        ds = load_dataset(args.dataset)
        env = make_eval_env(ds.meta.get("env_kwargs") or {})
        try:
            layout = ObservationLayout.from_env(env)
        finally:
            env.close()
        pols, report = fit_all(
            ds, layout, n_folds=args.folds, seed=args.seed, tol=args.tol, unknown=args.unknown
        )
        if sizes is not None:
            rows = usable_rows(ds)
            report["data_curve"] = data_curve(
                layout,
                np.asarray(ds.obs)[rows],
                reward_table(ds, unknown=args.unknown)[rows],
                ds.actions,
                sizes=sizes,
                known=np.asarray(ds.known)[rows],
                seed=args.seed,
            )
        src = {k: ds.meta.get(k) for k in ("sha256", "file", "split", "scenarios", "env_kwargs")}
        args.out.mkdir(parents=True, exist_ok=True)
        for name, pol in pols.items():
            save_policy(pol, args.out / f"{name}.json", dataset=src)
        from agents.model_files import atomic_write_text

        atomic_write_text(args.out / "report.json", json.dumps(report, indent=1) + "\n")
    except (ValueError, TypeError, OSError) as exc:
        print(f"agents.fitted: error: {exc}", file=sys.stderr)
        return 2
    ref = report["observation_limited_reference"]
    print(
        f"{report['n_scenarios_used']} scenarios: oracle (best known) "
        f"{report['oracle_mean_best_known']:.3f}, "
        f"do-nothing {report['do_nothing_mean']:.3f}; out-of-fold "
        + ", ".join(f"{k} {v:.3f}" for k, v in ref["out_of_fold_mean"].items())
        + f"; reduced action set {report['reduced_action_set']['n']} actions -> {args.out}"
    )
    if "data_curve" in report:
        cur = report["data_curve"]
        for name, v in cur["mean"].items():
            pts = ", ".join(f"{n}: {m:.3f}" for n, m in zip(cur["sizes"], v, strict=True))
            print(f"data curve ({cur['held_out']} held out) {name}: {pts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
