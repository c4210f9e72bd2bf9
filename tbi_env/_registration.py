"""Registers the Gymnasium environment ids of tbi-env (run on ``import tbi_env``)."""

from __future__ import annotations

import gymnasium

ENV_ID = "tbi_env/TrackMaintenance-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="tbi_env.envs.track_maintenance:TrackMaintenanceEnv",
        # gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
        vector_entry_point="tbi_env.envs.vector:TrackMaintenanceVectorEnv",
    )
