"""Read time histories from a solver result by their documented names."""

from __future__ import annotations

import numpy as np

# our name -> the result attribute
_NAMES = {
    "time": "time",
    "bridge_displacement": "bridge_displacement",
    "rail_minus_bridge": "rail_bridge_displacement",
    "contact_force": "contact_force",
}


def history(res, name: str) -> np.ndarray:
    """The time history ``name`` of a result (see ``_NAMES``)."""
    return np.asarray(getattr(res, _NAMES[name]))


def wheelset_on_bridge(res) -> np.ndarray:
    """(n_steps, n_wheelsets) bool: wheelset on the bridge."""
    return np.asarray(res.on_bridge, dtype=bool)
