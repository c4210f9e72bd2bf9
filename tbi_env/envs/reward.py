r"""Reward of the track-maintenance environment: maintenance cost vs ride comfort vs running safety.

.. math::

    r = \underbrace{-\frac{C}{C_0}}_{\texttt{reward\_cost}}
        \underbrace{- w_c \left(\frac{a_{max}}{a_{lim}}\right)^{p}}_{\texttt{reward\_comfort}}
        \underbrace{- w_s \frac{\max(0,\ u_{max} - u_{lim})}{1 - u_{lim}}
                    - P_{jump} \min\left(1, \frac{s_{max}}{s_{ref}}\right)}_{\texttt{reward\_safety}}

* ``C`` maintenance cost of the action [EUR] (:mod:`tbi_env.envs.maintenance`), ``C0 = cost_scale_eur``
  (default 10 000 EUR: one reward unit is 10 kEUR, about the cost of one tamping intervention on the
  modelled section).
* ``a_max`` peak vertical acceleration of the central car body [m/s²] over the passage, ``a_lim`` its
  limit, default 1.3 m/s² (Chinese HSR comfort limit of TB 10621-2014, the "good" level of EN 1990
  Annex A2); ``p`` = ``exponent`` (default 2): a smooth penalty, ``w_c`` at the limit.
* ``u_max`` peak wheel-unloading ratio ΔP/P [1] over the wheelsets on the bridge, ``u_lim`` the allowable
  value, default 0.6 (the quasi-static / allowable limit of GB 5599 and Chinese high-speed test
  practice): no safety cost below it, rising linearly to ``w_s`` at full unloading (u = 1); the transient
  limit 0.8 sits half way.
* ``s_max`` the largest lift of a wheel above the rail on the bridge [m] (the solver summary's
  ``separation_max``, > 0 only when a wheel lost contact), ``s_ref`` = ``separation_reference_m`` (default
  1 mm): a wheel jump costs in proportion to its height, up to ``P_jump`` (``contact_loss_penalty``, default
  10) for a lift of 1 mm or more. The term is graded so that the many tiny lifts of a rough passage
  (the default scenarios give 0.02 to about 1 mm) do not weigh as much as a real jump. When a summary has no
  ``separation_max``, a lost contact counts as a full-height jump.
* **Weights** (defaults ``w_c = 10``, ``w_s = 4``, ``P_jump = 10``): one decision stands for a whole
  maintenance interval (``interval_years``, 1 year by default) and the simulated passage for that
  interval's traffic, so the response penalties price a year of exposure against a one-off maintenance
  cost: being at the comfort limit costs as much as 100 kEUR, full unloading 40 kEUR, a 1 mm wheel jump
  another 100 kEUR. With these values neither doing nothing nor treating every band is the best policy over
  the scenario distribution (docs/environment.md, "Reward trade-off"). The car-body term is usually the
  smaller one: on this bridge the peak car-body acceleration is 0.15-0.6 m/s² on most sections and reaches
  the 1.3 m/s² limit only on the worst ones.
* **Solver failure** (divergence, non-finite results): ``reward_comfort = 0`` and
  ``reward_safety = -divergence_penalty`` (default 25, worse than the physical outcomes: the safety term
  is at most 14 and the comfort term reached about 11 in the scenario distribution); the cost term is kept
  (Grid2Op: failure is data, the episode ends with the reason in info).

The total is the python sum of the three terms in this order, so ``reward == sum(terms.values())`` exactly.

The interface
-------------
A reward function is any object ``reward_fn(summary, cost) -> (total, terms)``:

* ``summary``: the solver summary of the passage (``PassageResult.summary()``, a dict of plain values:
  ``carbody_acceleration_max`` [m/s²], ``unloading_ratio_max`` [1], ``contact_lost``, ``separation_max``
  [m], ``bridge_acceleration_max`` [m/s²], ...), or ``None`` when the solver failed;
* ``cost``: the cost breakdown of the action [EUR] (``MaintenanceModel.cost_eur``, with the total in
  ``maintenance_cost_eur``);
* ``terms``: a dict ``name -> value`` (python floats) whose python sum, in order, is ``total`` exactly.

The env puts each term in ``info["reward_<name>"]``; the episode records, the monitor keys and the CSV
columns of :mod:`agents` follow :data:`REWARD_TERMS` (the info keys of :class:`RewardFn`'s
``term_names``). A new term of the default reward is one field and one line in :class:`RewardFn`
(``docs/extending.md``). Callables of the v0 keyword form (``maintenance_cost_eur=...,
carbody_acceleration_max=..., ...``) are still accepted (:class:`KeywordReward`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

INFO_PREFIX = "reward_"
"""``info`` key of a reward term ``name``: ``"reward_" + name``."""


def info_key(name: str) -> str:
    """The ``info`` key of a reward term (``"cost" -> "reward_cost"``)."""
    return INFO_PREFIX + name


@dataclass(frozen=True, kw_only=True)
class RewardFn:
    """Default reward (see the module docstring). Call it to get ``(total, terms)``.

    Attributes
    ----------
    cost_scale_eur : float
        ``C0``, cost per reward unit [EUR], > 0. Default 10 000.
    comfort_weight : float
        ``w_c`` [1], >= 0. Default 10.
    carbody_acceleration_limit : float
        ``a_lim`` [m/s²], > 0. Default 1.3.
    safety_weight : float
        ``w_s``, safety cost at full unloading [1], >= 0. Default 4.
    unloading_ratio_limit : float
        ``u_lim``, the unloading ratio where the safety cost starts [1], in [0, 1). Default 0.6.
    contact_loss_penalty : float
        ``P_jump``, penalty of a wheel jump of height >= ``separation_reference_m`` [1], >= 0. Default 10.
    separation_reference_m : float
        ``s_ref`` [m], > 0. Default 1e-3.
    divergence_penalty : float
        Safety term when the solver fails [1], >= 0. Default 25.
    exponent : float
        ``p``, exponent of the comfort term [1], >= 1. Default 2.
    """

    term_names: ClassVar[tuple[str, ...]] = ("cost", "comfort", "safety")
    """Names of the terms, in the order they are summed (info keys ``reward_<name>``)."""
    judged_info_keys: ClassVar[dict[str, str]] = {
        "carbody_acceleration": "carbody_acceleration_max",
        "unloading_ratio": "unloading_ratio_max",
        "wheel_lift": "contact_lost",
    }
    """The ``info`` keys of the quantities this reward judges against its limits: the car-body acceleration
    [m/s²] and the unloading ratio [1] (compared with ``carbody_acceleration_limit`` and
    ``unloading_ratio_limit``) and the wheel-lift verdict (bool). The episode records of :mod:`agents` count
    exceedances on these. Here the raw peaks and any sample with a lost contact."""

    cost_scale_eur: float = 10_000.0
    comfort_weight: float = 10.0
    carbody_acceleration_limit: float = 1.3
    safety_weight: float = 4.0
    unloading_ratio_limit: float = 0.6
    contact_loss_penalty: float = 10.0
    separation_reference_m: float = 1e-3
    divergence_penalty: float = 25.0
    exponent: float = 2.0

    def __post_init__(self) -> None:
        def num(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"reward_fn.{name} must be a finite number, got {v!r}")
            return float(v)

        for name in ("cost_scale_eur", "carbody_acceleration_limit", "separation_reference_m"):
            if num(name) <= 0:
                raise ValueError(f"reward_fn.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("comfort_weight", "safety_weight", "contact_loss_penalty", "divergence_penalty"):
            if num(name) < 0:
                raise ValueError(f"reward_fn.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 <= num("unloading_ratio_limit") < 1:
            raise ValueError(
                f"reward_fn.unloading_ratio_limit must be in [0, 1), got {self.unloading_ratio_limit!r}"
            )
        if num("exponent") < 1:
            raise ValueError(f"reward_fn.exponent must be >= 1, got {self.exponent!r}")

    @classmethod
    def from_value(cls, value: Any) -> Any:
        """``None`` -> defaults; a dict -> ``RewardFn(**dict)``; a reward object or callable as is.

        A callable of the v0 keyword form (it cannot take ``(summary, cost)`` positionally) is wrapped in
        a :class:`KeywordReward`.
        """
        if value is None:
            return cls()
        if isinstance(value, Mapping):
            known = {f.name for f in fields(cls)}
            unknown = set(value) - known
            if unknown:
                raise ValueError(f"reward_fn: unknown field(s) {sorted(unknown)}; valid: {sorted(known)}")
            return cls(**dict(value))
        if callable(value):
            return value if _takes_summary_and_cost(value) else KeywordReward(value)
        raise TypeError(f"reward_fn must be None, a dict or a callable, got {type(value).__name__}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def __call__(
        self, summary: Mapping[str, Any] | None, cost: Mapping[str, float]
    ) -> tuple[float, dict[str, float]]:
        """Return ``(total, terms)``; ``terms`` has the keys :attr:`term_names` (python floats).

        Parameters
        ----------
        summary : mapping or None
            Solver summary of the passage: ``carbody_acceleration_max`` (peak vertical acceleration of the
            central car body [m/s²]), ``unloading_ratio_max`` (peak wheel-unloading ratio [1]),
            ``contact_lost`` (whether any wheel lost contact) and optionally ``separation_max`` (largest lift
            of a wheel above the rail [m], <= 0 in contact; missing, None or non-finite: unknown, and a lost
            contact then counts as a full-height jump). ``None``: the solver failed (the responses are
            ignored, the safety term is ``-divergence_penalty``).
        cost : mapping
            Cost breakdown of the action; ``cost["maintenance_cost_eur"]`` is the total [EUR].
        """
        c = -float(cost["maintenance_cost_eur"]) / self.cost_scale_eur
        if summary is None:
            comfort = 0.0
            safety = -float(self.divergence_penalty)
        else:
            a = float(summary["carbody_acceleration_max"]) / self.carbody_acceleration_limit
            comfort = -self.comfort_weight * abs(a) ** self.exponent
            ul = self.unloading_ratio_limit
            excess = max(0.0, min(float(summary["unloading_ratio_max"]), 1.0) - ul) / (1.0 - ul)
            safety = -self.safety_weight * excess
            if bool(summary["contact_lost"]):
                separation_max = summary.get("separation_max")
                if separation_max is None or not math.isfinite(float(separation_max)):
                    severity = 1.0
                else:
                    severity = min(1.0, max(0.0, float(separation_max)) / self.separation_reference_m)
                safety -= self.contact_loss_penalty * severity
        terms = {"cost": float(c), "comfort": float(comfort), "safety": float(safety)}
        total = float(sum(terms.values()))
        return total, terms


REWARD_TERMS: tuple[str, ...] = tuple(info_key(n) for n in RewardFn.term_names)
"""The info keys of the default reward's terms (``reward_cost``, ``reward_comfort``, ``reward_safety``):
the reward columns of the episode records and CSVs and the default monitor keys of :mod:`agents`."""


def _takes_summary_and_cost(fn: Callable) -> bool:
    """Whether ``fn`` can be called as ``fn(summary, cost)`` (the reward interface of this module)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # no signature (some builtins): assume the current interface
        return True
    try:
        sig.bind(None, {})
    except TypeError:
        return False
    return True


class KeywordReward:
    """Adapter of a v0 keyword reward to the ``(summary, cost)`` interface.

    The wrapped callable is called as the v0 env called it: ``fn(maintenance_cost_eur=...,
    carbody_acceleration_max=..., unloading_ratio_max=..., contact_lost=..., separation_max=...,
    diverged=False)``, or after a solver failure with ``nan`` responses, ``contact_lost=False`` and
    ``diverged=True``. It returns ``(total, terms)`` with terms keyed by info key (``"reward_cost"``) or by
    name; the adapter strips the ``reward_`` prefix, so the info keys stay the same.
    """

    def __init__(self, fn: Callable[..., tuple[float, Mapping[str, float]]]):
        self.fn = fn

    def __call__(
        self, summary: Mapping[str, Any] | None, cost: Mapping[str, float]
    ) -> tuple[float, dict[str, float]]:
        c = cost["maintenance_cost_eur"]
        if summary is None:
            total, terms = self.fn(
                maintenance_cost_eur=c,
                carbody_acceleration_max=math.nan,
                unloading_ratio_max=math.nan,
                contact_lost=False,
                diverged=True,
            )
        else:
            total, terms = self.fn(
                maintenance_cost_eur=c,
                carbody_acceleration_max=float(summary["carbody_acceleration_max"]),
                unloading_ratio_max=float(summary["unloading_ratio_max"]),
                contact_lost=bool(summary["contact_lost"]),
                separation_max=summary.get("separation_max"),
                diverged=False,
            )
        return total, {k.removeprefix(INFO_PREFIX): v for k, v in terms.items()}

    def __getattr__(
        self, name: str
    ) -> Any:  # limits etc. of the wrapped object (env.carbody_acceleration_limit)
        if name == "fn":
            raise AttributeError(name)
        return getattr(self.fn, name)

    def __repr__(self) -> str:
        return f"KeywordReward({self.fn!r})"


@dataclass(frozen=True, kw_only=True)
class StandardRewardFn(RewardFn):
    """The reward of ``tbi_env/TrackMaintenance-v1``: :class:`RewardFn`'s terms, weights and limits, judged on
    the metrics as the standards define them (:mod:`tbi_env.envs.metrics`) instead of raw peaks.

    - ``reward_comfort = -w_c (a_w / a_lim)^p`` with ``a_w`` the peak of the central car body's vertical
      acceleration weighted with EN 12299's Wb (``summary["carbody_acceleration_weighted_max"]``) [m/s²],
      ``a_lim`` = 1.3 m/s² (EN 1990 Annex A2, "good");
    - ``reward_safety = -w_s max(0, u_f - u_lim) / (1 - u_lim) - P_jump min(1, h / s_ref)`` with ``u_f`` the
      peak unloading ratio of the wheel forces low-passed at 20 Hz (EN 14363;
      ``summary["unloading_ratio_filtered_max"]``) and ``h`` the largest lift of a wheel that stayed above
      ``h_min`` for at least ``t_min`` (``summary["wheel_lift_max"]``, counted only when
      ``summary["wheel_lifted"]``) [m];
    - ``reward_cost`` as :class:`RewardFn`; a solver failure gives ``reward_comfort = 0`` and
      ``reward_safety = -k · divergence_penalty``.

    ``k`` = ``exposure_scale`` multiplies both exposure terms (comfort and safety) and keeps their ratios
    (v0's prices of comfort, unloading and a wheel jump relative to each other); the cost term is not
    scaled. v0's weights were set so that neither doing nothing nor treating every band is the best policy
    on v0's network, a run-down line whose passages exceed the limits often. On the calibrated network of v1
    the same passage penalties are about 50 times smaller (do-nothing: -0.12 against -6.3 on v0), and with
    ``k = 1`` doing nothing is the best action in every scenario. The default ``k = 30`` restores v0's
    principle on the calibrated network: maintenance is then best in about a third of the scenarios, the best
    constant action tamps the middle bands, and treating every band is worse than doing nothing
    (``docs/environment-v1.md``, "The scale of the exposure terms"). Read ``k`` as the traffic whose
    exposure one decision carries, in units of the passage the env simulates; ``k = 1`` gives the
    per-passage penalties.

    The other fields are :class:`RewardFn`'s (same defaults, same checks). The summary must carry the
    metric keys, i.e. come from an env with ``metrics`` on (v1) or be extended with
    ``tbi_env.envs.metrics.StandardMetrics()(result)``; a summary without them raises ``KeyError`` naming
    the missing keys.
    """

    required_keys: ClassVar[tuple[str, ...]] = (
        "carbody_acceleration_weighted_max",
        "unloading_ratio_filtered_max",
        "wheel_lifted",
        "wheel_lift_max",
    )
    judged_info_keys: ClassVar[dict[str, str]] = {
        "carbody_acceleration": "carbody_acceleration_weighted_max",
        "unloading_ratio": "unloading_ratio_filtered_max",
        "wheel_lift": "wheel_lifted",
    }

    exposure_scale: float = 30.0
    """``k``, the factor on the comfort and safety terms [1], > 0. Default 30."""

    def __post_init__(self) -> None:
        super().__post_init__()
        k = self.exposure_scale
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not math.isfinite(k) or k <= 0:
            raise ValueError(f"reward_fn.exposure_scale must be a finite number > 0, got {k!r}")

    def __call__(
        self, summary: Mapping[str, Any] | None, cost: Mapping[str, float]
    ) -> tuple[float, dict[str, float]]:
        """Return ``(total, terms)``; ``terms`` has the keys :attr:`term_names` (python floats)."""
        c = -float(cost["maintenance_cost_eur"]) / self.cost_scale_eur
        k = float(self.exposure_scale)
        if summary is None:
            comfort = 0.0
            safety = -k * float(self.divergence_penalty)
        else:
            missing = [k for k in self.required_keys if k not in summary]
            if missing:
                raise KeyError(
                    f"StandardRewardFn needs the filtered metrics {missing} in the summary (an env with "
                    f"metrics='standard', or the summary extended with StandardMetrics()(result))"
                )
            a = float(summary["carbody_acceleration_weighted_max"]) / self.carbody_acceleration_limit
            comfort = -self.comfort_weight * abs(a) ** self.exponent
            ul = self.unloading_ratio_limit
            u = float(summary["unloading_ratio_filtered_max"])
            excess = max(0.0, min(u, 1.0) - ul) / (1.0 - ul)
            safety = -self.safety_weight * excess
            if bool(summary["wheel_lifted"]):
                h = max(0.0, float(summary["wheel_lift_max"]))
                safety -= self.contact_loss_penalty * min(1.0, h / self.separation_reference_m)
            comfort, safety = k * comfort, k * safety
        terms = {"cost": float(c), "comfort": float(comfort), "safety": float(safety)}
        total = float(sum(terms.values()))
        return total, terms


__all__ = ["INFO_PREFIX", "REWARD_TERMS", "KeywordReward", "RewardFn", "StandardRewardFn", "info_key"]
