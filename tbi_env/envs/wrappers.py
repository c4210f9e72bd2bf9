"""Wrappers of the track-maintenance env.

:class:`DiscreteActions` turns the ``MultiDiscrete([K] * n_bands)`` action of
``tbi_env/TrackMaintenance-v0`` into ``Discrete(k)`` over a chosen list of actions, e.g. the reduced action
set of a full-feedback dataset (:func:`agents.fitted.reduced_action_set`: the actions that are best in at
least one scenario), so that an agent learns over those ``k`` actions only::

    from tbi_env.envs.wrappers import DiscreteActions

    env = DiscreteActions(gymnasium.make("tbi_env/TrackMaintenance-v0"), [[0] * 8, [0, 0, 0, 0, 0, 2, 2, 2]])
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(1)  # the second action

``info["action"]`` (the env's) is the MultiDiscrete action that was applied.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

__all__ = ["DiscreteActions"]


class DiscreteActions(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """``Discrete(k)`` action ``i`` -> the wrapped env's ``MultiDiscrete`` action ``actions[i]``.

    Parameters
    ----------
    env : gymnasium.Env
        An env with a ``MultiDiscrete`` action space (``tbi_env/TrackMaintenance-v0``).
    actions : array_like
        (k, n_bands) integer actions, each in the wrapped action space, distinct, k >= 1.
    """

    def __init__(self, env: gym.Env, actions: Sequence[Sequence[int]] | np.ndarray):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.MultiDiscrete):
            raise TypeError(
                f"DiscreteActions needs an env with a MultiDiscrete action space, got {type(space).__name__}"
            )
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError):
            raise ValueError("actions must be a (k, n_bands) array of integers") from None
        nvec = np.asarray(space.nvec)
        if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] != nvec.size:
            raise ValueError(f"actions must have shape (k >= 1, {nvec.size}), got {a.shape}")
        if a.size and not np.issubdtype(a.dtype, np.integer):
            if not np.all(np.isfinite(a.astype(float))) or not np.all(a == np.round(a)):
                raise ValueError("actions must hold integers")
        a = a.astype(np.int64)
        bad = np.flatnonzero(np.any((a < 0) | (a >= nvec[None, :]), axis=1))
        if bad.size:
            raise ValueError(
                f"actions[{int(bad[0])}] = {a[bad[0]].tolist()} is outside the action space "
                f"MultiDiscrete({nvec.tolist()}) (codes 0..nvec-1 per band)"
            )
        if np.unique(a, axis=0).shape[0] != a.shape[0]:
            raise ValueError("actions must be distinct (an action appears twice)")
        gym.utils.RecordConstructorArgs.__init__(self, actions=a.tolist())  # gymnasium can re-make it
        self.actions = a
        self.action_space = gym.spaces.Discrete(a.shape[0])

    def action(self, action) -> np.ndarray:
        """The MultiDiscrete action of index ``action`` (an int in ``0 .. k - 1``)."""
        arr = np.asarray(action)
        if arr.shape != () or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"action must be an integer in 0..{self.actions.shape[0] - 1}, got {action!r}")
        i = int(arr)
        if not 0 <= i < self.actions.shape[0]:
            raise ValueError(f"action must be an integer in 0..{self.actions.shape[0] - 1}, got {i}")
        return self.actions[i].astype(self.env.action_space.dtype, copy=True)
