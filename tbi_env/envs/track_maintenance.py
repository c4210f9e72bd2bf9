"""The Gymnasium environment ``tbi_env/TrackMaintenance-v0`` (see :class:`TrackMaintenanceEnv`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from tbi_env.envs._threads import limited_threads
from tbi_env.envs.deterioration import DeteriorationModel
from tbi_env.envs.maintenance import MaintenanceModel, Treatment
from tbi_env.envs.reward import REWARD_TERMS, RewardFn, info_key
from tbi_env.envs.scenarios import (
    DEFAULT_SPLIT,
    SCENARIO_SET_VERSION,
    SPLIT_SIZES,
    ScenarioGenerator,
    ScenarioId,
    check_scenario,
    scenario_seed_sequence,
    spawn_streams,
    validate_bands,
)
from tbi_env.envs.spaces import ActionCodec, ObservationCodec, band_label
from tbi_env.irregularity import Profile, SpectralSample
from tbi_env.physics import checks
from tbi_env.physics.errors import DivergenceError
from tbi_env.physics.newmark import DT_ABS_MAX, DT_ABS_MIN

DEFAULT_BANDS: list[list[float]] = [
    [0.1, 1.0],
    [1.0, 5.0],
    [5.0, 12.0],
    [12.0, 20.0],
    [20.0, 30.0],
    [30.0, 60.0],
    [60.0, 90.0],
    [90.0, 150.0],
]
"""The paper's sub-intervals of 0.1-150 m (its Sections 4.1 and 4.2) [m]."""

_SUMMARY_KEYS = ("carbody_acceleration_max", "unloading_ratio_max", "contact_lost")

SOLVER_ERRORS: tuple[type[BaseException], ...] = (
    DivergenceError,
    FloatingPointError,
    ArithmeticError,
    np.linalg.LinAlgError,
)
"""Exceptions of a solve that `step` turns into a solver failure (``info["solver_failed"]``), never raised."""


@dataclasses.dataclass(frozen=True, eq=False)
class _PendingStep:
    """What the first half of `TrackMaintenanceEnv.step` prepared for the solver and for the second half."""

    action: np.ndarray  # decoded action (n_bands,) int (= treatment.action)
    treatment: Treatment  # the decision: decoded action and per-band factors, computed once
    rms_before: np.ndarray  # true band RMS before the decision [m]
    rms_after: np.ndarray  # true band RMS after the maintenance [m]
    treated: Any  # SpectralSample after the maintenance (full band)
    cost: dict[str, float]  # cost breakdown [EUR]
    profile: Profile  # the anti-aliased, treated irregularity the passage runs on [m]
    passage_kwargs: dict[str, Any]  # tbi_env.simulate keyword arguments besides ``irregularity``
    speed_kmh: float  # speed of this passage [km/h]
    resolved_wavelength_min_m: float  # anti-aliasing cut-off of this passage [m]


class TrackMaintenanceEnv(gym.Env):
    r"""## Description

    Track-maintenance decisions for a high-speed railway bridge, judged by a full train-rail-bridge
    interaction (TRBI) simulation. Each decision chooses, for every wavelength band of the vertical rail
    irregularity, to **leave** it, **grind** it or **tamp** it. The maintenance is applied to the
    irregularity in the spectral domain (same phases, band amplitudes multiplied by the method's
    wavelength-dependent residual factor), then a train passes over the paper's six-span bridge
    (``tbi_env.simulate``: finite-element rail and bridge beams, 10-DOF vehicles, Hertz contact with
    loss of contact), and the reward weighs the maintenance cost against the ride comfort (peak
    vertical acceleration of the central car body) and the running safety (peak wheel-unloading ratio,
    wheel jumps).

    By default an episode is **one decision and one passage** (a contextual bandit). With
    ``passages > 1`` the same track (same phases: "track memory") is travelled repeatedly, one
    decision before each passage, deteriorating between passages by an exponential band-wise model
    (`tbi_env.envs.deterioration`) with the treated bands restored by the maintenance.

    **Two clocks and the resolved band.** One `step` is one maintenance decision and one passage; in the
    sequential mode consecutive decisions are `interval_years` apart (default 1 year). Inside a passage the
    solver integrates with a fixed time step `dt` (default 5e-4 s). A wheel at speed `v` samples the rail
    every `v * dt`, so the irregularity handed to the solver is **anti-aliased in the spectral domain**:
    only wavelengths `lambda >= lambda_c = v * dt * n` are kept (`n` = `steps_per_wavelength`, default 10),
    e.g. `lambda_c` = 0.28 / 0.42 / 0.56 m at 200 / 300 / 400 km/h. Against the fully resolved 0.1-150 m
    band this biases the peak unloading ratio low by at most about 7 % and the car-body acceleration by
    < 0.1 % (the project's convergence study, `bench/convergence.py`). Shorter waves are outside the model's
    resolved band: they are still observed and still treated (what a recording car measures, what a
    grinding machine removes), but they do not excite the simulated dynamics. `dt=None` instead resolves the
    whole first band (`dt = lambda_min / (n v)`, about 1e-4 s: a paper-model passage then takes ~5-10x
    longer). `env.unwrapped.resolved_wavelength_min_m()` and `info["resolved_wavelength_min_m"]` give
    `lambda_c`.

    The model follows *Vibration of Train-Rail-Bridge Interaction Considering Rail Irregularity with
    Arbitrary Wavelength*, Int. J. Engineering 28(4), 2015, doi 10.5829/idosi.ije.2015.28.04a.04 (the paper); the
    irregularity is the German high-speed spectrum (low interference) of its Eq. (1) over 0.1-150 m.

    ## Action Space

    `MultiDiscrete([3] * n_bands)`: one method per wavelength band, **0 = leave, 1 = grind, 2 = tamp**.
    Default bands (the paper's sub-intervals) [m]: 0.1-1, 1-5, 5-12, 12-20, 20-30, 30-60, 60-90, 90-150.

    | method | residual amplitude factor rho(lambda) | default numbers (source) |
    |---|---|---|
    | grind | `1 - (1 - r_g) / (1 + (lambda/lambda_g)^2)`: short waves, fading over 1-3 m | r_g = 0.2, lambda_g = 1 m (residual 0.1-0.3 below 0.3 m, INNOTRACK D4.5.5; grinding/milling up to ~1 m, some machines ~3 m) |
    | tamp | `1 - (1 - r_t) / (1 + (3 m/lambda)^2) / (1 + (lambda/25 m)^2)`: 3-25 m, weakly beyond on both sides | r_t = 0.4 (residual 0.4-0.7 on 3-25 m: a 30-60 % D1 SD reduction, Audley & Andrews 2013; D1 = 3-25 m, EN 13848-1) |

    The factor applied to a treated band is `min(1, max(rho(lambda), 0.5 * rms_nominal / rms_now))`: no
    treatment brings a band below half the nominal spectrum's RMS (as-new quality), and none increases
    it. Cost = a mobilisation cost per method used (5 000 EUR each: about one hour of possession at
    50 293 SEK/h) + per band treated, cost per metre x treated length (grinding 4.4 EUR/m = 50 SEK/m,
    tamping 3.5 EUR/m = 40 SEK/m; Swedish LCC code `abdeaitali/rurut`, INNOTRACK D4.5.5).
    The treated length is the irregularity window, i.e. all track the train runs on in the model
    (bridge and approach embankments; `env.unwrapped.treated_length_m`, 545 m for the paper model).
    All of these are fields of the `Method` objects of `MaintenanceModel.methods` (argument `maintenance`),
    which also set the action space: `len(methods) + 1` choices per band, code `i + 1` = `methods[i]`. The
    optional preset `maintenance="three-methods"` adds stone-blowing (3-70 m) as code 3, so its action space
    is `MultiDiscrete([4] * n_bands)`; the default stays the two methods above (docs/extending.md). Invalid
    actions (wrong shape, values outside {0, 1, 2}, non-integer or non-numeric values) raise `ValueError`.

    ## Observation Space

    A flat `Box` of `float32` with finite bounds, what a track-recording car measures before the decision
    (`env.unwrapped.observation_names`, `observation_units`; physical value = obs x `observation_scale`):

    | index | name | unit | scaling (obs = ...) | bounds |
    |---|---|---|---|---|
    | 0 .. n-1 | `band_rms_<lmin>-<lmax>m` | mm | band RMS / nominal band RMS | [0, 25] |
    | n | `speed` | km/h | speed / 400 km/h | [0, 1.5] |
    | n+1 .. 2n (only if passages > 1) | `years_since_<lmin>-<lmax>m` | yr | years since the band was last treated / 10 yr | [0, 5] |
    | 2n+1 (only if passages > 1) | `passages_left` | 1 | passages still to run / passages | [0, 1] |

    The band RMS is the RMS over the irregularity window of the band component of the irregularity, with
    optional relative measurement noise (`observation_noise`, a normal factor `1 + sigma * N(0, 1)`, drawn
    from the scenario's own noise stream); the nominal band RMS is `sqrt` of the nominal spectrum's variance
    over the band (0.019, 0.19, 0.49, 0.64, 0.76, 1.35, 1.34, 1.82 mm for the default bands and german-low),
    so a band entry reads as the band's amplitude factor relative to the nominal spectrum. Values beyond the
    bounds are clipped.

    ## Rewards

    `reward = reward_cost + reward_comfort + reward_safety` (the python sum of the three terms, exactly):

    - `reward_cost = -C / C0`, with `C` the maintenance cost [EUR] and `C0 = 10 000 EUR`;
    - `reward_comfort = -w_c * (a_max / 1.3 m/s^2)^2`, `a_max` the peak vertical acceleration of the
      central car body, 1.3 m/s^2 the comfort limit (TB 10621-2014; "good" in EN 1990 Annex A2), `w_c = 10`;
    - `reward_safety = -w_s * max(0, u_max - 0.6) / (1 - 0.6) - 10 * min(1, s_max / 1 mm)`, `u_max` the
      peak wheel-unloading ratio on the bridge (no cost up to the allowable 0.6, `w_s = 4` at full unloading,
      the transient limit 0.8 half way; GB 5599), `s_max` the largest wheel lift above the rail
      (`summary["separation_max"]`, > 0 only when a wheel lost contact): a wheel jump costs in proportion to
      its height, 10 for 1 mm or more.

    One decision stands for a maintenance interval (`interval_years`, default 1 year) and its passage for that
    interval's traffic, so the response penalties price a year of exposure against a one-off cost (at the
    comfort limit 100 kEUR-equivalent, at full unloading 40 kEUR, a 1 mm wheel jump 100 kEUR more).

    A solver failure (divergence, non-finite output) ends the episode with `info["solver_failed"] = True`, the
    reason in `info["failure_reason"]`, `reward_comfort = 0` and `reward_safety = -25` (`divergence_penalty`);
    it never raises inside `step`. All weights, limits and penalties are fields of `RewardFn` (argument
    `reward_fn`); any object `reward_fn(summary, cost) -> (total, terms)` can replace it (`summary` the solver
    summary or `None` after a failure, `cost` the cost breakdown, `terms` a dict `name -> value` summing to
    `total`; callables of the v0 keyword form are also accepted). Every term `name` is in `info` as
    `reward_<name>` (`env.unwrapped.reward_terms`: `reward_cost`, `reward_comfort`, `reward_safety`) with
    `maintenance_cost_eur`, the cost breakdown `cost`, `carbody_acceleration_max` [m/s^2],
    `unloading_ratio_max`, `contact_lost`, the solver `summary`, `speed_kmh`, `resolved_wavelength_min_m`,
    `band_rms_true_mm` (before the maintenance) and `band_rms_true_after_mm`, `action`, `scenario`, `passage`,
    `solver_failed`, `failure_reason`. No wall-clock time is put in `info`.

    With the defaults neither doing nothing nor treating everything is optimal over the scenario
    distribution; a condition-dependent policy does better (docs/environment.md, "Reward trade-off").

    v1 (`StandardRewardFn`) judges the same terms on the standard metrics (`carbody_acceleration_weighted_max`,
    `unloading_ratio_filtered_max`, `wheel_lifted` with `wheel_lift_max`) and multiplies the comfort and
    safety terms by `exposure_scale` (default 30), which restores this trade-off on its calibrated network
    (docs/environment-v1.md). `env.unwrapped.judged_info_keys` names the info keys the reward judges.

    ## Starting State

    `reset(seed=None, options=None)` draws a scenario. Without options, a scenario index of the
    **train** split is drawn from `self.np_random`; `options={"scenario": k}` uses scenario `k` of the
    **validation** split (0..99) and `options={"scenario": k, "split": "train" | "validation" | "test"}`
    any split (test 0..1999; train 0..2^62-1). Scenario `(split, k)` is built from
    `numpy.random.SeedSequence([tag, version, split code, k])` alone (`tbi_env.envs.scenarios`), so it is the
    same in every process and every env instance, random resets never produce a validation or test
    scenario, and every policy can be evaluated on exactly the same passages. A scenario fixes:

    - the train speed, uniform on `speed_range_kmh` (default 200-400 km/h, the paper's range);
    - the track condition per band, for a network of sections at inspection time from as-new to well beyond
      the intervention level: post-maintenance quality `q ~ LogNormal(log 0.5, 0.35)` (median = the as-new
      floor of the maintenance model), years since the band was last treated `age ~ U(0, 8)`, growth rate
      `b = b_nominal * LogNormal(0, 0.3)` (b_nominal 0.3 /yr below 1 m, 0.2 /yr for 1-25 m, 0.12 /yr for
      25-70 m, 0.08 /yr beyond), and amplitude factor `c = q * exp(b * age)` relative to the nominal spectrum:
      1-30 m bands median about 1.1, 5-95 % about 0.43-3.7; 0.1-1 m (corrugation, fastest growth) median 1.6,
      95 % about 9; 30-150 m median 0.72. `c = 1` is alert-level track (nominal D1 standard deviation about
      1.1 mm, EN 13848-5 alert range 1.0-1.5 mm at 230-300 km/h), the intervention level is roughly 1.3-2x
      the alert level (EN 13848-5), the German high-interference spectrum is `c = 1.64`;
    - a fresh irregularity sample of the nominal spectrum over the full band (random phases on a long
      periodic grid, `tbi_env.irregularity.sample_spectrum`) covering the whole wheel path, with the
      band amplitudes multiplied by `c`;
    - the speeds of later passages and the measurement noise (separate streams).

    ## Episode End

    - **Termination**: after `passages` passages (default 1, so every `step` terminates), or at once when
      the solver fails (`info["solver_failed"]`).
    - **Truncation**: never by the environment (`truncated` is always `False`); register or wrap with a
      `TimeLimit` if you want one.

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | `model` | `"paper"` | solver model: a preset name (`"paper"`, `"small"` — a shorter, coarser model **for tests only**), a TOML path, or a `ModelConfig` (not JSON-able) |
    | `bands` | the 8 paper sub-intervals | contiguous wavelength bands `[[lmin, lmax], ...]` [m]; the sample covers `[bands[0][0], bands[-1][1])` |
    | `spectrum` | `"german-low"` | nominal PSD (`tbi_env.irregularity.spectrum_names()`) |
    | `speed_range_kmh` | `[200.0, 400.0]` | train-speed range [km/h] |
    | `passages` | `1` | passages (decisions) per episode |
    | `dt` | `5e-4` | fixed solver time step [s]; the input is anti-aliased to `lambda >= v * dt * steps_per_wavelength`. `None`: `min(dt_max, lmin / (steps_per_wavelength * v))` per speed, no cut-off |
    | `steps_per_wavelength` | `10.0` | time steps per shortest simulated wavelength (anti-aliasing criterion; replaces the model's `solver.steps_per_wavelength`); `None`: the model's value |
    | `contact_loss` | `True` | allow wheel-rail separation in the solver |
    | `sample_dx_m` | `0.05` | spacing of the irregularity grid [m] (<= lmin / 2) |
    | `observation_noise` | `0.0` | relative std of the band-RMS measurement noise [1] |
    | `treated_length_m` | `None` | length charged per band treated [m]; `None`: the irregularity window |
    | `maintenance` | `None` | `MaintenanceModel`, a preset name (`"three-methods"`), a TOML path, or a dict (`methods`, `floor_fraction`, `preset`, or the v0 keys such as `tamp_residual`) |
    | `deterioration` | `None` | `DeteriorationModel` or dict (`interval_years` = 1, `growth_rate_per_year`, `growth_rate_sigma`) |
    | `reward_fn` | `None` | `RewardFn` or dict of its fields (weights, limits, penalties), or a reward object / callable |
    | `scenario_generator` | `None` | `ScenarioGenerator` or dict (`quality_median`, `quality_sigma`, `age_max_years`); with `version=1` also a network preset name or TOML path (`tbi_env.envs.scenarios_v1`) |
    | `max_threads` | `1` | BLAS/numba threads during a solve (scoped; `None` leaves them alone) |
    | `render_mode` | `None` | `"rgb_array"` (matplotlib, headless) or `"ansi"` |
    | `version` | `0` | `1`: the v1 defaults (`tbi_env/TrackMaintenance-v1`, docs/environment-v1.md): standard metrics, `StandardRewardFn`, the calibrated network |
    | `metrics` | `None` | `"standard"`, a dict of `StandardMetrics` fields or a `StandardMetrics`: the filtered metrics in the summary and `info` (v1's default); `None`: none (v0) |

    Every default is a plain JSON value, so `env.spec.to_json()` works; passing objects instead of dicts is
    allowed but then the spec no longer serialises.

    **Hooks** (on `env.unwrapped`; none of them touches the env's random generator): `bands`, `n_bands`,
    `spectral_sample` (the current `SpectralSample`, before the decision), `speed_kmh`, `scenario_id`,
    `band_rms_true_mm`, `band_condition` (amplitude factors vs nominal), `years_since_treated`,
    `treatment(action)` (the `Treatment`: the decoded action and each band's factor, as `step` computes it
    once), `treated_sample(action)` (the `SpectralSample` after an action, full band),
    `band_component(band_index, method)` (the anti-aliased `Profile` of one band after one method),
    `passage_profile(action)` (the
    `Profile` `step` simulates: the left-to-right sum of the band components, bit for bit),
    `passage_kwargs()` (the exact keyword arguments besides `irregularity` that `step` passes to
    `tbi_env.simulate`: `speed_kmh`, `model` (the env's `ModelConfig`), `dt`, `contact_loss`),
    `resolved_wavelength_min_m(speed_kmh=None)`, `passage_metrics(result)` (the standard metrics of a
    `PassageResult`, as `step` adds them with `metrics` on), `step_summary(result)` (the summary `step` scores for a
    solver outcome: None for a failed passage, the standard metrics joined with `metrics` on),
    `reward_from_summary(summary, action)` (`(reward, terms)` exactly as `step` computes them), `residual_factor(method, wavelength_m)`, `cost_breakdown(action)`,
    `reward_terms`, `decode_observation(obs)`, `observation_scale`, `carbody_acceleration_limit`,
    `unloading_ratio_limit`, `judged_info_keys`, `scenario_set_version`, `treated_length_m`, `irregularity_window`, `passage`.

    ## Version History

    - v0: initial release (scenario-set version 2).
    - v1: metrics as the standards define them (wheel forces low-passed at 20 Hz, wheel lift by height and
      duration, EN 12299 Wb-weighted car-body acceleration) in the reward and `info`, beside the raw peaks;
      a calibrated network (scenario-set version 3, `tbi_env/presets/network-v1.toml`); same spaces.
      Before its first release (2026-12-25), its exposure terms gained the factor `exposure_scale` = 30:
      with v0's weights unscaled, doing nothing was the best action in every scenario.
    """  # noqa: E501 (markdown table rows are one line each)

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(
        self,
        *,
        model: Any = "paper",
        bands: Sequence[Sequence[float]] | None = None,
        spectrum: str = "german-low",
        speed_range_kmh: Sequence[float] = [200.0, 400.0],  # noqa: B006  (JSON list; never mutated)
        passages: int = 1,
        dt: float | None = 5e-4,
        steps_per_wavelength: float | None = 10.0,
        contact_loss: bool = True,
        sample_dx_m: float = 0.05,
        observation_noise: float = 0.0,
        treated_length_m: float | None = None,
        maintenance: Any = None,
        deterioration: Any = None,
        reward_fn: Any = None,
        scenario_generator: Any = None,
        max_threads: int | None = 1,
        render_mode: str | None = None,
        version: int = 0,
        metrics: Any = None,
    ) -> None:
        from tbi_env.irregularity import spectrum as _spectrum

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        if render_mode == "rgb_array":
            from tbi_env._optional import require

            require("matplotlib", extra="plot", feature="render_mode='rgb_array'")
        self.render_mode = render_mode
        self._bands = tuple(validate_bands(DEFAULT_BANDS if bands is None else bands))
        if isinstance(passages, bool) or not isinstance(passages, (int, np.integer)) or passages < 1:
            raise ValueError(f"passages must be an integer >= 1, got {passages!r}")
        self._passages = int(passages)
        if dt is not None and not (checks.is_real(dt) and DT_ABS_MIN <= dt <= DT_ABS_MAX):
            raise ValueError(
                f"dt must be None or a time step in [{DT_ABS_MIN:g}, {DT_ABS_MAX:g}] s, got {dt!r}"
            )
        self._dt = None if dt is None else float(dt)
        if steps_per_wavelength is not None and not (
            isinstance(steps_per_wavelength, (int, float))
            and not isinstance(steps_per_wavelength, bool)
            and 1.0 <= steps_per_wavelength <= 1000.0
        ):
            raise ValueError(
                f"steps_per_wavelength must be None or a number in [1, 1000], got {steps_per_wavelength!r}"
            )
        self._spw_arg = None if steps_per_wavelength is None else float(steps_per_wavelength)
        self._contact_loss = checks.boolean("contact_loss", contact_loss, style="must")
        if not (checks.is_real(sample_dx_m) and 0 < sample_dx_m <= self._bands[0][0] / 2):
            raise ValueError(
                f"sample_dx_m must be in (0, lambda_min / 2 = {self._bands[0][0] / 2:g}] m,"
                f" got {sample_dx_m!r}"
            )
        self._sample_dx = float(sample_dx_m)
        if not (checks.is_real(observation_noise) and 0 <= observation_noise < np.inf):
            raise ValueError(f"observation_noise must be a finite number >= 0, got {observation_noise!r}")
        self._noise = float(observation_noise)
        if max_threads is not None and (
            isinstance(max_threads, bool) or not isinstance(max_threads, int) or max_threads < 1
        ):
            raise ValueError(f"max_threads must be None or an integer >= 1, got {max_threads!r}")
        self._max_threads = max_threads

        self._spectrum = _spectrum(spectrum)
        self._spectrum_name = self._spectrum.name
        self.maintenance = MaintenanceModel.from_value(maintenance)
        self.deterioration = DeteriorationModel.from_value(deterioration)
        if isinstance(version, bool) or version not in (0, 1):
            raise ValueError(f"version must be 0 or 1, got {version!r}")
        self.version = int(version)
        if self.version == 1:  # the v1 defaults (explicit arguments still win)
            from tbi_env.envs.reward import StandardRewardFn
            from tbi_env.envs.scenarios_v1 import DEFAULT_NETWORK, load_network

            reward_fn = StandardRewardFn.from_value(reward_fn)
            if scenario_generator is None or isinstance(scenario_generator, str | Mapping):
                over = dict(scenario_generator) if isinstance(scenario_generator, Mapping) else {}
                if list(speed_range_kmh) != [200.0, 400.0] and "speed_range_kmh" not in over:
                    over["speed_range_kmh"] = speed_range_kmh
                name = scenario_generator if isinstance(scenario_generator, str) else DEFAULT_NETWORK
                scenario_generator = load_network(name, **over)
            metrics = "standard" if metrics is None else metrics
        from tbi_env.envs.metrics import StandardMetrics

        self.metrics = StandardMetrics.from_value(metrics)
        self.reward_fn = RewardFn.from_value(reward_fn)
        self.scenario_generator = ScenarioGenerator.from_value(
            scenario_generator,
            speed_range_kmh=tuple(speed_range_kmh)
            if isinstance(speed_range_kmh, list | tuple | np.ndarray)
            else speed_range_kmh,
        )
        self._nominal_rates = self.deterioration.nominal_rates(self._bands)
        self._scenario_version = int(
            getattr(self.scenario_generator, "scenario_set_version", SCENARIO_SET_VERSION)
        )
        if hasattr(self.scenario_generator, "group_index"):  # a network of band groups: every band in one
            self.scenario_generator.group_index(self._bands)

        # the solver model and the irregularity window it needs
        self._model_arg = model
        self._model_cfg = self._load_model(model, self._spw_arg)
        self._x0, self._length = self._wheel_path_window(self._model_cfg)
        self._check_resources()
        if treated_length_m is None:
            self._treated_length = float(self._length)
        elif checks.is_real(treated_length_m) and 0 <= treated_length_m < np.inf:
            self._treated_length = float(treated_length_m)
        else:
            raise ValueError(
                f"treated_length_m must be None or a finite number >= 0 [m], got {treated_length_m!r}"
            )

        self._nominal_rms_m = np.array([self._spectrum.rms(b) for b in self._bands])
        self._action_codec = ActionCodec(len(self._bands), self.maintenance.names)
        self._obs_codec = ObservationCodec(
            bands=self._bands,
            nominal_rms_mm=tuple(float(v) for v in 1e3 * self._nominal_rms_m),
            sequential=self._passages > 1,
            passages=self._passages,
        )
        self.action_space = self._action_codec.space
        self.observation_space = self._obs_codec.space

        # episode state: None until reset() (gymnasium: reset() before step(); _require_reset checks),
        # so typed as it is once set
        self._sample: SpectralSample = None  # type: ignore[assignment]  # before the next decision
        self._rms_now_m: np.ndarray = None  # type: ignore[assignment]  # (n_bands,) band RMS of _sample [m]
        self._speed_kmh: float = None  # type: ignore[assignment]
        self._scenario: ScenarioId = None  # type: ignore[assignment]
        self._condition: np.ndarray = None  # type: ignore[assignment]  # (n_bands,) factor vs nominal [1]
        self._years_since: np.ndarray = None  # type: ignore[assignment]  # (n_bands,) [yr]
        self._rates: np.ndarray = None  # type: ignore[assignment]  # (n_bands,) [1/yr]
        self._run_rng: np.random.Generator = None  # type: ignore[assignment]
        self._noise_rng: np.random.Generator = None  # type: ignore[assignment]
        self._passage = 0
        self._done = False
        self._last: dict[str, Any] | None = None  # data of the last passage, for render
        self._closed = False

    # ------------------------------------------------------------------------------------ model
    @staticmethod
    def _load_model(model: Any, steps_per_wavelength: float | None):
        """The ModelConfig the env simulates: loaded once, with the env's resolution criterion.

        ``steps_per_wavelength`` replaces ``solver.steps_per_wavelength`` (it only sets the anti-aliasing
        cut-off, ``dt=None``'s step and the solver's under-resolution warning; with a fixed ``dt`` the
        dynamics do not depend on it).
        """
        import dataclasses

        import tbi_env

        if isinstance(model, str):
            cfg = tbi_env.load_model(model)
        elif hasattr(model, "solver") and hasattr(model, "bridge"):
            cfg = model
        else:
            raise TypeError(
                f"model must be a preset name, a TOML path or a ModelConfig, got {type(model).__name__}"
            )
        if steps_per_wavelength is not None and cfg.solver.steps_per_wavelength != steps_per_wavelength:
            cfg = dataclasses.replace(
                cfg, solver=dataclasses.replace(cfg.solver, steps_per_wavelength=float(steps_per_wavelength))
            )
        return cfg

    def _check_resources(self) -> None:
        """Refuse (at construction) an env whose scenario sample or slowest passage would exceed the
        memory limit (:mod:`tbi_env.physics.limits`; ``TBI_MEMORY_LIMIT``), before anything is allocated."""
        from tbi_env.physics.api import check_passage_memory, passage_memory
        from tbi_env.physics.irregularity import _window_points, check_sample_memory, grid_points

        n_grid = grid_points(self._length, self._sample_dx, self._bands[-1][1])
        check_sample_memory(n_grid, _window_points(self._length, self._sample_dx))
        slowest = self._timing(self.scenario_generator.speed_range_kmh[0])
        check_passage_memory(self._model_cfg, slowest.n_steps)
        # what one more copy of this env holds (check_copies_memory): its sample's lines (k, amplitude,
        # phase: at most n_grid / 2 of them) and, when the copies' passages run as one batch, a passage
        self._copy_memory = {
            "scenario samples": 3 * 8 * (n_grid // 2),
            **{f"passages: {k}": v for k, v in passage_memory(self._model_cfg, slowest.n_steps).items()},
        }

    def check_copies_memory(self, n: int) -> int:
        """Refuse (``MemoryLimitError``, a ValueError) ``n`` copies of this env held at once with their
        passages run as one batch (a vector env of ``num_envs = n``), before the copies are made;
        return the estimated bytes."""
        from tbi_env.physics import limits
        from tbi_env.physics.solver import model_memory

        parts = {k: n * v for k, v in self._copy_memory.items()}
        parts["assembled model"] = sum(model_memory(self._model_cfg).values())
        return limits.check_memory(f"{n} sub-environments", parts, advice="use fewer sub-environments")

    def _wheel_path_window(self, cfg) -> tuple[float, float]:
        """(x0, length) [m] of the irregularity window: the modelled rail, extended if needed to every
        position a wheel reaches at the fastest speed of the range (the wheel path of
        ``tbi_env.physics.timing.passage_timing``, one step beyond the last, 1 m to spare)."""
        before, after = cfg.embankment_lengths
        lo, hi = -float(before), float(cfg.bridge.length + after)
        t = self._timing(self.scenario_generator.speed_range_kmh[1], cfg)
        lo = min(lo, t.wheel_path_m[0] - 1.0)
        hi = max(hi, t.front_position_m(t.n_steps + 1) + 1.0)
        return lo, hi - lo

    # -------------------------------------------------------------------------------- properties
    @property
    def bands(self) -> tuple[tuple[float, float], ...]:
        """Wavelength bands ``((lmin, lmax), ...)`` [m], one per action entry."""
        return self._bands

    @property
    def n_bands(self) -> int:
        return len(self._bands)

    @property
    def passages(self) -> int:
        return self._passages

    @property
    def observation_names(self) -> list[str]:
        """Name of every observation entry, in order."""
        return self._obs_codec.names

    @property
    def observation_units(self) -> list[str]:
        """Physical unit of every observation entry."""
        return self._obs_codec.units

    @property
    def observation_scale(self) -> np.ndarray:
        """Physical value = observation x scale (float64, one per entry; no offsets)."""
        c = self._obs_codec
        s = list(c.nominal_rms_mm) + [c.SPEED_SCALE_KMH]
        if c.sequential:
            s += [c.AGE_SCALE_YEARS] * self.n_bands + [float(self._passages)]
        return np.asarray(s, dtype=float)

    @property
    def band_rms_observation_names(self) -> list[str]:
        return [f"band_rms_{band_label(b)}" for b in self._bands]

    @property
    def speed_observation_name(self) -> str:
        return "speed"

    def decode_observation(self, obs: np.ndarray) -> dict[str, float]:
        """Physical values of an observation, ``{name: value}`` (mm, km/h, yr, 1)."""
        o = np.asarray(obs, dtype=float)
        if o.shape != self.observation_space.shape:
            raise ValueError(f"obs must have shape {self.observation_space.shape}, got {o.shape}")
        return {n: float(v) for n, v in zip(self.observation_names, o * self.observation_scale, strict=True)}

    @property
    def nominal_band_rms_mm(self) -> np.ndarray:
        """RMS of the nominal spectrum in each band [mm], shape (n_bands,)."""
        return 1e3 * self._nominal_rms_m.copy()

    @property
    def carbody_acceleration_limit(self) -> float:
        """Comfort limit of the reward [m/s²] (``nan`` for a custom reward without one)."""
        return float(getattr(self.reward_fn, "carbody_acceleration_limit", math.nan))

    @property
    def unloading_ratio_limit(self) -> float:
        """Unloading-ratio limit of the reward [1] (``nan`` for a custom reward without one)."""
        return float(getattr(self.reward_fn, "unloading_ratio_limit", math.nan))

    @property
    def scenario_set_version(self) -> int:
        """Version of the scenario set this env draws from (v0: 2; v1: its network's, 3); part of every
        scenario's seed, so two envs of different versions never share a scenario."""
        return int(self._scenario_version)

    @property
    def judged_info_keys(self) -> dict[str, str]:
        """The ``info`` keys of what the reward judges against its limits.

        ``{"carbody_acceleration": ..., "unloading_ratio": ..., "wheel_lift": ...}``: the car-body
        acceleration [m/s²] compared with :attr:`carbody_acceleration_limit`, the unloading ratio [1]
        compared with :attr:`unloading_ratio_limit`, and the wheel-lift verdict (bool). v0 (``RewardFn``):
        the raw peaks and ``contact_lost`` (any sample with a lost contact); v1 (``StandardRewardFn``): the
        Wb-weighted car body peak, the 20 Hz unloading ratio and ``wheel_lifted``. A custom reward declares
        its own with a ``judged_info_keys`` attribute, else v0's are used. The episode records of
        ``agents`` count exceedances on these.
        """
        return dict(getattr(self.reward_fn, "judged_info_keys", RewardFn.judged_info_keys))

    @property
    def treated_length_m(self) -> float:
        """Length charged per band treated [m]."""
        return self._treated_length

    @property
    def irregularity_window(self) -> tuple[float, float]:
        """``(x0, length)`` [m] of the irregularity sample (the modelled rail)."""
        return self._x0, self._length

    def residual_factor(self, method: int, wavelength_m: np.ndarray) -> np.ndarray:
        """Residual amplitude factor of a method [1] (without the quality floor), see `MaintenanceModel`."""
        return self.maintenance.residual(method, wavelength_m)

    def _require_reset(self) -> None:
        if self._sample is None:
            raise RuntimeError("call reset() before using the environment's scenario (no scenario loaded)")

    @property
    def spectral_sample(self):
        """The current irregularity as a ``SpectralSample`` (before the next decision)."""
        self._require_reset()
        return self._sample

    @property
    def speed_kmh(self) -> float:
        """Train speed of the next passage [km/h]."""
        self._require_reset()
        return float(self._speed_kmh)

    @property
    def scenario_id(self) -> ScenarioId:
        """The current scenario (split, index, version); ``.to_dict()`` gives it as a dict."""
        self._require_reset()
        return self._scenario

    @property
    def passage(self) -> int:
        """Index of the next passage in the episode (0-based; equals ``passages`` once the episode ended)."""
        self._require_reset()
        return int(self._passage)

    @property
    def band_rms_true_mm(self) -> np.ndarray:
        """True RMS of each band of the current irregularity over the window [mm], shape (n_bands,)."""
        self._require_reset()
        return 1e3 * self._rms_now_m.copy()

    @property
    def band_condition(self) -> np.ndarray:
        """Amplitude factor of each band relative to the nominal spectrum [1], shape (n_bands,)."""
        self._require_reset()
        return self._condition.copy()

    @property
    def years_since_treated(self) -> np.ndarray:
        """Years since each band was last treated [yr], shape (n_bands,)."""
        self._require_reset()
        return self._years_since.copy()

    # ------------------------------------------------------------------------------ maintenance
    def treatment(self, action: Any) -> Treatment:
        """The :class:`~tbi_env.envs.maintenance.Treatment` of ``action`` on the current track.

        No side effect.

        The decoded action and, per band, the factor applied to its spectral amplitudes (quality floor
        included; ``None`` where the band is left). ``step`` computes it once and uses it for the next
        state, the cost and the solver's profile.
        """
        self._require_reset()
        return self.maintenance.treatment(
            self._action_codec.decode(action), self._rms_now_m, self._nominal_rms_m
        )

    def treated_sample(self, action: Any):
        """The ``SpectralSample`` after applying ``action`` to the current irregularity (no side effects)."""
        return self._treated_sample(self.treatment(action))

    def _treated_sample(self, treatment: Treatment):
        factors = treatment.band_factors(self._bands)
        return self._sample.scaled(factors) if factors else self._sample

    def band_component(self, band_index: int, method: int):
        """``Profile`` of band ``band_index`` after ``method`` (an action code: 0 leave, 1 grind, 2 tamp by
        default) [m], **anti-aliased**.

        Only the band's wavelengths the solver resolves at the next passage's speed are kept
        (``lambda >= resolved_wavelength_min_m()``); a band entirely below that cut-off gives a zero profile.
        All components share the x grid of the irregularity window, and the profile ``step`` passes to
        ``tbi_env.simulate`` is exactly ``band_component(0, a[0]).r + band_component(1, a[1]).r + ...``
        summed left to right in band order (bit for bit).
        """
        self._require_reset()
        if (
            isinstance(band_index, bool)
            or not isinstance(band_index, (int, np.integer))
            or not (0 <= band_index < self.n_bands)
        ):
            raise ValueError(f"band_index must be an integer in [0, {self.n_bands - 1}], got {band_index!r}")
        m = self.maintenance.check_code(method)
        phi = (
            None
            if m == 0
            else self.maintenance.band_factor(
                m, float(self._rms_now_m[band_index]), float(self._nominal_rms_m[band_index])
            )
        )
        return self._band_component(band_index, phi, self.resolved_wavelength_min_m())

    def _band_component(self, band_index: int, phi: Any, lam_c: float) -> Profile:
        """Anti-aliased profile of one band with factor ``phi`` (None: untreated) at cut-off ``lam_c`` [m]."""
        band = self._bands[band_index]
        if band[1] <= lam_c:  # nothing of this band is resolved: zero profile on the window grid
            x = self._sample.x
            return Profile(x=x, r=np.zeros_like(x), band=band, spectrum=self._spectrum_name)
        part = self._sample.restricted((max(band[0], lam_c), band[1]))
        if phi is not None:
            part = part.scaled({band: phi})
        return part.profile()

    def passage_profile(self, action: Any):
        """The ``Profile`` ``step`` passes to ``tbi_env.simulate`` for ``action`` (treated, anti-aliased) [m].

        It is the left-to-right sum of :meth:`band_component` over the bands, with ``band`` metadata
        ``(resolved_wavelength_min_m(), bands[-1][1])``.
        """
        return self._passage_profile(self.treatment(action), self.resolved_wavelength_min_m())

    def _passage_profile(self, treatment: Treatment, lam_c: float) -> Profile:
        r: Any = None  # (n,) sum of the band components [m] (there is at least one band)
        for k, phi in enumerate(treatment.factors):
            c = self._band_component(k, phi, lam_c).r
            r = c if r is None else r + c
        return Profile(x=self._sample.x, r=r, band=(lam_c, self._bands[-1][1]), spectrum=self._spectrum_name)

    def cost_breakdown(self, action: Any) -> dict[str, float]:
        """Cost breakdown of an action [EUR] (see `MaintenanceModel.cost_eur`)."""
        return self.maintenance.cost_eur(self._action_codec.decode(action), self._treated_length)

    # ----------------------------------------------------------------------------------- solver
    def resolved_wavelength_min_m(self, speed_kmh: float | None = None) -> float:
        """Shortest wavelength passed to the solver [m] at ``speed_kmh`` (default: the next passage's speed).

        ``lambda_c = v * dt * n`` with ``n`` = ``steps_per_wavelength`` (anti-aliasing: the solver
        gets at least n time steps per wavelength), and never below the first band's lower edge. With
        ``dt=None`` the step itself resolves the first band, so ``lambda_c = bands[0][0]``.
        """
        if speed_kmh is None:
            self._require_reset()
            speed_kmh = self._speed_kmh
        lam0 = self._bands[0][0]
        if self._dt is None:
            return float(lam0)
        return float(max(lam0, self._timing(speed_kmh).resolved_wavelength_min_m))

    def _timing(self, speed_kmh: float, model=None):
        """The physics' ``PassageTiming`` of a passage at ``speed_kmh`` [km/h] (time step, steps, wheel
        path, resolved wavelength; ``tbi_env.physics.timing.passage_timing``): the env's ``dt``, or with
        ``dt=None`` the automatic step that resolves the first band (``lambda_min = bands[0][0]``)."""
        from tbi_env.physics.timing import passage_timing

        dt = "auto" if self._dt is None else self._dt
        cfg = self._model_cfg if model is None else model
        return passage_timing(cfg, speed_kmh, dt, lambda_min=self._bands[0][0])

    def passage_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``tbi_env.simulate`` for the next passage, besides ``irregularity``."""
        self._require_reset()
        return {
            "speed_kmh": float(self._speed_kmh),
            "model": self._model_cfg,
            "dt": self._timing(self._speed_kmh).dt,
            "contact_loss": self._contact_loss,
        }

    def _run_passage(
        self, profile, kwargs: Mapping[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any] | None, str]:
        """Run the solver; return (result or None, summary or None, failure reason or "").

        ``kwargs``: the ``tbi_env.simulate`` keyword arguments besides ``irregularity`` (default:
        :meth:`passage_kwargs`).
        """
        import tbi_env

        kw = self.passage_kwargs() if kwargs is None else kwargs
        with limited_threads(self._max_threads):
            try:
                res = tbi_env.simulate(irregularity=profile, **kw)
            except SOLVER_ERRORS as exc:
                res = exc
            return self._passage_outcome(res)

    @staticmethod
    def _passage_outcome(res: Any) -> tuple[Any, dict[str, Any] | None, str]:
        """(result or None, summary or None, failure reason or "") of one solver outcome.

        ``res`` is a ``PassageResult`` or the exception the solver raised or returned (``simulate_batch``
        gives a ``DivergenceError`` instance in a failed passage's place).
        """
        if isinstance(res, BaseException):
            return None, None, f"{type(res).__name__}: {res}"
        try:
            summary = _plain(dict(res.summary()))
        except SOLVER_ERRORS as exc:
            return None, None, f"{type(exc).__name__}: {exc}"
        bad = [k for k in _SUMMARY_KEYS if k not in summary]
        if bad:
            return None, None, f"solver summary lacks {bad}"
        nonfinite = [k for k in _SUMMARY_KEYS[:2] if not math.isfinite(float(summary[k]))]
        if nonfinite:
            return None, None, f"non-finite solver output: {nonfinite}"
        # other undefined entries (e.g. a maximum over an empty set) become None: JSON-able and == comparable
        summary = {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()
        }
        return res, summary, ""

    def passage_metrics(self, result: Any) -> dict[str, Any]:
        """The standard metrics (``tbi_env.envs.metrics.METRIC_KEYS``) of a ``PassageResult``, as ``step``
        adds them to the summary (the env's ``metrics``, or the defaults when it has none)."""
        from tbi_env.envs.metrics import StandardMetrics

        return (self.metrics or StandardMetrics())(result)

    def step_summary(self, result: Any) -> dict[str, Any] | None:
        """The summary ``step`` scores for one solver outcome, for passages solved outside the env.

        ``result`` is a ``PassageResult`` of ``tbi_env.simulate(irregularity=passage_profile(a),
        **passage_kwargs())`` (or of ``simulate_batch``), or the exception the solver raised or returned.
        Returns None where ``step`` would judge the passage a solver failure, else the solver summary with
        the standard metrics (:meth:`passage_metrics`) joined when the env has ``metrics`` on (v1).
        ``reward_from_summary(step_summary(result), a)`` is then ``step``'s reward, bit for bit.
        """
        result, summary, _ = self._passage_outcome(result)
        if summary is not None and self.metrics is not None:
            summary = {**summary, **self.passage_metrics(result)}
        return summary

    # ----------------------------------------------------------------------------------- reward
    def reward_from_summary(
        self, summary: Mapping[str, Any] | None, action: Any
    ) -> tuple[float, dict[str, float]]:
        """``(reward, terms)`` for a solver summary and an action, exactly as ``step`` computes them.

        ``summary=None`` (or one with non-finite values) is treated as a solver failure.
        """
        cost = self.maintenance.cost_eur(self._action_codec.decode(action), self._treated_length)
        diverged = summary is None or any(
            isinstance(summary.get(k), float) and not math.isfinite(summary[k]) for k in _SUMMARY_KEYS
        )
        return self._reward(cost, None if diverged else summary)

    def _reward(
        self, cost: Mapping[str, float], summary: Mapping[str, Any] | None
    ) -> tuple[float, dict[str, float]]:
        """``(reward, {info key: term})`` of the reward function for a cost breakdown and a summary (None:
        the solver failed)."""
        total, terms = self.reward_fn(summary, cost)
        return float(total), {info_key(k): float(v) for k, v in terms.items()}

    @property
    def reward_terms(self) -> tuple[str, ...]:
        """The info keys of the reward terms (``reward_<name>``): the reward function's ``term_names``
        (:data:`~tbi_env.envs.reward.REWARD_TERMS` when it declares none)."""
        names = getattr(self.reward_fn, "term_names", None)
        return REWARD_TERMS if names is None else tuple(info_key(n) for n in names)

    # ------------------------------------------------------------------------------- scenarios
    def _load_scenario(self, split: str, index: int) -> None:
        from tbi_env.irregularity import sample_spectrum

        seq = scenario_seed_sequence(split, index, self._scenario_version)
        rng_cond, rng_irr, rng_run, rng_noise = spawn_streams(seq)
        gen = self.scenario_generator
        cond = gen.draw_condition(
            rng_cond,
            self._nominal_rates,
            self.deterioration.growth_rate_sigma,
            **({"bands": self._bands} if hasattr(gen, "group_index") else {}),
        )
        nominal = sample_spectrum(
            self._spectrum,
            length=self._length,
            dx=self._sample_dx,
            band=(self._bands[0][0], self._bands[-1][1]),
            rng=rng_irr,
            x0=self._x0,
        )
        factors = cond.factors
        self._sample = nominal.scaled({b: float(c) for b, c in zip(self._bands, factors, strict=True)})
        self._rms_now_m = np.asarray(self._sample.band_rms(self._bands), dtype=float)
        self._condition = np.asarray(factors, dtype=float)
        self._years_since = np.asarray(cond.age_years, dtype=float)
        self._rates = np.asarray(cond.growth_rate_per_year, dtype=float)
        self._speed_kmh = float(cond.speed_kmh)
        self._scenario = ScenarioId(split, int(index), self._scenario_version)
        self._run_rng, self._noise_rng = rng_run, rng_noise
        self._passage = 0
        self._done = False

    def _observe(self) -> np.ndarray:
        rms_mm = 1e3 * self._rms_now_m
        if self._noise > 0:
            rms_mm = rms_mm * np.maximum(
                0.0, 1.0 + self._noise * self._noise_rng.standard_normal(self.n_bands)
            )
        return self._obs_codec.encode(
            rms_mm, self._speed_kmh, self._years_since, self._passages - self._passage
        )

    # --------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = set(options) - {"scenario", "split"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: 'scenario', 'split'")
        if "scenario" in options:
            split, index = check_scenario(options.get("split", DEFAULT_SPLIT), options["scenario"])
        elif "split" in options:
            raise ValueError(
                "options['split'] needs options['scenario'] (the scenario index within the split)"
            )
        else:
            split, index = "train", int(self.np_random.integers(0, SPLIT_SIZES["train"]))
        self._load_scenario(split, index)
        self._last = None
        if self.render_mode is not None:
            self._last = {
                "profile_before": self._sample.profile(),
                "profile_after": None,
                "result": None,
                "info": None,
            }
        obs = self._observe()
        info = {
            "scenario": self._scenario.to_dict(),
            "speed_kmh": float(self._speed_kmh),
            "band_rms_true_mm": 1e3 * self._rms_now_m.copy(),
            "band_condition": self._condition.copy(),
            "years_since_treated": self._years_since.copy(),
            "passage": 0,
        }
        return obs, info

    def step(self, action: Any):
        pending = self._prepare_step(action)
        outcome = self._run_passage(pending.profile, pending.passage_kwargs)
        return self._finish_step(pending, outcome)

    def _prepare_step(self, action: Any) -> _PendingStep:
        """First half of :meth:`step`: check the state, decode the action, build the passage (no side effect).

        Raises like ``step`` (``RuntimeError`` before ``reset`` / after the end, ``ValueError`` for an
        invalid action). The returned :class:`_PendingStep` holds the profile and the ``tbi_env.simulate``
        keyword arguments of the passage (``irregularity=pending.profile, **pending.passage_kwargs``) and
        the pre-step data :meth:`_finish_step` needs. Nothing of the env changes until ``_finish_step``.
        """
        if self._sample is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated); call reset() before step()")
        treatment = self.maintenance.treatment(  # the action decoded once, the band factors computed once
            self._action_codec.decode(action), self._rms_now_m, self._nominal_rms_m
        )
        treated = self._treated_sample(treatment)
        lam_c = self.resolved_wavelength_min_m()
        return _PendingStep(
            action=treatment.action,
            treatment=treatment,
            rms_before=self._rms_now_m.copy(),
            rms_after=np.asarray(treated.band_rms(self._bands), dtype=float),
            treated=treated,
            cost=self.maintenance.cost_eur(treatment.action, self._treated_length),
            profile=self._passage_profile(treatment, lam_c),
            passage_kwargs=self.passage_kwargs(),
            speed_kmh=float(self._speed_kmh),
            resolved_wavelength_min_m=lam_c,
        )

    def _finish_step(self, pending: _PendingStep, outcome: tuple[Any, dict[str, Any] | None, str]):
        """Second half of :meth:`step`: reward, info, track advance, observation, ``terminated``.

        ``outcome`` is ``(result or None, summary or None, failure reason or "")`` as returned by
        :meth:`_run_passage` / :meth:`_passage_outcome` (``summary=None``: the solver failed). Returns
        ``step``'s 5-tuple.
        """
        a, rms_before, rms_after, cost = pending.action, pending.rms_before, pending.rms_after, pending.cost
        summary: Any  # None when the solver failed (failed below)
        result, summary, failure = outcome
        if self.metrics is not None and summary is not None:  # the standard metrics join the summary
            summary = {**summary, **self.passage_metrics(result)}
        reward, terms = self._reward(cost, summary)
        failed = summary is None

        info: dict[str, Any] = dict(terms)
        info.update(
            {
                "maintenance_cost_eur": cost["maintenance_cost_eur"],
                "cost": cost,
                "carbody_acceleration_max": math.nan
                if failed
                else float(summary["carbody_acceleration_max"]),
                "unloading_ratio_max": math.nan if failed else float(summary["unloading_ratio_max"]),
                "contact_lost": False if failed else bool(summary["contact_lost"]),
                "summary": {} if failed else summary,
                "speed_kmh": pending.speed_kmh,
                "resolved_wavelength_min_m": pending.resolved_wavelength_min_m,
                "band_rms_true_mm": 1e3 * rms_before,
                "band_rms_true_after_mm": 1e3 * rms_after,
                "action": [int(v) for v in a],
                "scenario": self._scenario.to_dict(),
                "passage": int(self._passage),
                "solver_failed": bool(failed),
                "failure_reason": failure,
            }
        )
        if self.metrics is not None:
            from tbi_env.envs.metrics import METRIC_KEYS

            failed_values = {"wheel_lifted": False, "wheel_lift_events": 0}
            info.update({k: (failed_values.get(k, math.nan) if failed else summary[k]) for k in METRIC_KEYS})
        if self.render_mode is not None:
            self._last = {
                "profile_before": self._sample.profile(),
                "profile_after": pending.profile,
                "result": result,
                "info": {k: v for k, v in info.items() if k != "summary"},
            }

        # advance the track to the next decision: treated bands restored, then one interval of growth
        self._passage += 1
        treated_mask = pending.treatment.treated
        self._years_since = np.where(treated_mask, 0.0, self._years_since) + self.deterioration.interval_years
        growth = self.deterioration.growth_factors(self._rates)
        self._sample = pending.treated.scaled({b: float(g) for b, g in zip(self._bands, growth, strict=True)})
        self._rms_now_m = rms_after * growth
        self._condition = self._condition * (rms_after / np.where(rms_before > 0, rms_before, 1.0)) * growth
        terminated = bool(self._passage >= self._passages or failed)
        if not terminated:
            self._speed_kmh = self.scenario_generator.draw_speed(self._run_rng)
        self._done = terminated
        obs = self._observe()
        return obs, float(reward), terminated, False, info

    # ---------------------------------------------------------------------------------- render
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'ansi'")
            return None
        from tbi_env.envs import render as _render

        if self.render_mode == "ansi":
            return _render.render_ansi(self)
        return _render.render_rgb(self)

    def close(self) -> None:
        self._last = None
        self._closed = True

    # ------------------------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_last"] = None  # render data only
        return state


def _plain(d: Mapping[str, Any]) -> dict[str, Any]:
    """Summary values as plain python floats / bools / ints (JSON-able, comparable with ==)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, (bool, np.bool_)):
            out[k] = bool(v)
        elif isinstance(v, (int, np.integer)):
            out[k] = int(v)
        elif isinstance(v, (float, np.floating)):
            out[k] = float(v)
        elif isinstance(v, np.ndarray):
            out[k] = v.tolist()
        else:
            out[k] = v
    return out


__all__ = ["TrackMaintenanceEnv", "DEFAULT_BANDS", "REWARD_TERMS"]
