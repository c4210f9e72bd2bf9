"""Gymnasium environments of tbi-env.

``tbi_env/TrackMaintenance-v0`` -> :class:`~tbi_env.envs.track_maintenance.TrackMaintenanceEnv`
(registered on ``import tbi_env``). Collaborators that can be injected (or given as dicts of their
fields): :class:`~tbi_env.envs.maintenance.MaintenanceModel` (its
:class:`~tbi_env.envs.maintenance.Method` objects, or a preset name:
:func:`~tbi_env.envs.maintenance.maintenance_preset_names`), :class:`~tbi_env.envs.reward.RewardFn`,
:class:`~tbi_env.envs.deterioration.DeteriorationModel`, :class:`~tbi_env.envs.scenarios.ScenarioGenerator`.
:class:`~tbi_env.envs.wrappers.DiscreteActions` trains on a list of actions (``Discrete(k)``).
"""

from tbi_env.envs.deterioration import DeteriorationModel
from tbi_env.envs.maintenance import (
    GRIND,
    LEAVE,
    METHODS,
    TAMP,
    MaintenanceModel,
    Method,
    Treatment,
    load_maintenance,
    maintenance_preset_names,
)
from tbi_env.envs.reward import REWARD_TERMS, RewardFn
from tbi_env.envs.scenarios import (
    DEFAULT_SPLIT,
    SCENARIO_SET_VERSION,
    SPLIT_SIZES,
    ScenarioGenerator,
    ScenarioId,
    n_scenarios,
)
from tbi_env.envs.track_maintenance import DEFAULT_BANDS, TrackMaintenanceEnv
from tbi_env.envs.wrappers import DiscreteActions

__all__ = [
    "DEFAULT_BANDS",
    "DEFAULT_SPLIT",
    "GRIND",
    "LEAVE",
    "METHODS",
    "REWARD_TERMS",
    "SCENARIO_SET_VERSION",
    "SPLIT_SIZES",
    "TAMP",
    "DeteriorationModel",
    "DiscreteActions",
    "MaintenanceModel",
    "Method",
    "RewardFn",
    "ScenarioGenerator",
    "ScenarioId",
    "TrackMaintenanceEnv",
    "Treatment",
    "load_maintenance",
    "maintenance_preset_names",
    "n_scenarios",
]
