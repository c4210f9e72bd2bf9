"""A reduced discrete action set: PPO acting in ``Discrete(k)`` over ``k`` rows of the env's actions.

``tbi_env/TrackMaintenance-v0`` acts in ``MultiDiscrete(nvec)`` (one code per wavelength band: 0 leave, 1
grind, 2 tamp; 3^8 = 6 561 actions with the default eight bands). A full-feedback dataset shows that only a
few of them are ever the best one (:func:`agents.fitted.reduced_action_set`); ``train.py --action-set FILE``
lets PPO choose among those ``k`` only. Action ``i`` of the learner is the env's action ``actions[i]``:

- :class:`ActionSet` is the table (``k`` distinct rows of ``n_bands`` codes, each in ``0 .. nvec[b] - 1``)
  with the ``nvec`` it was checked against; :meth:`ActionSet.lookup` maps a batch of indices to rows;
- :func:`parse_action_set` / :func:`load_action_set` read ``{"actions": [[...], ...]}`` (also the
  ``action_set.json`` a run saves), or a fitted report (``agents/results/fitted/report.json``:
  ``{"reduced_action_set": {"actions": [...]}}``), and refuse anything else naming the option, the value
  and the valid range;
- a run saves the table as ``action_set.json`` next to its models (``<out>/`` and ``<out>/checkpoints/``;
  :func:`action_set_next_to` finds it), which :class:`agents.evaluation.SB3Policy` reads, so a
  ``Discrete(k)`` model predicts the env's ``MultiDiscrete`` actions.

The files are plain JSON (nothing executed).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ACTION_SET_FILE",
    "ACTION_SET_FORMAT",
    "ACTION_SET_VERSION",
    "ActionSet",
    "action_set_next_to",
    "load_action_set",
    "parse_action_set",
]

ACTION_SET_FILE = "action_set.json"
"""The name of the action table saved next to a run's models."""
ACTION_SET_FORMAT = "tbi-env/action-set"
"""The ``format`` field of a saved action table."""
ACTION_SET_VERSION = 1
"""The ``version`` field of a saved action table."""

MAX_FILE_BYTES = 16 * 2**20
"""The most bytes an action-set file may have (the full table of 6 561 actions of 8 bands is ~0.2 MB)."""


@dataclass(frozen=True, eq=False)
class ActionSet:
    """``k`` distinct actions of a ``MultiDiscrete(nvec)`` action space, the ``Discrete(k)`` actions of PPO.

    Build it with :func:`parse_action_set` (which checks it); the constructor checks nothing.

    Attributes
    ----------
    actions : numpy.ndarray
        (k, n_bands) int64: row ``i`` is the env's action of index ``i`` (one code per band).
    nvec : tuple of int
        The env's ``MultiDiscrete`` sizes the rows were checked against (codes ``0 .. nvec[b] - 1``).
    """

    actions: np.ndarray
    nvec: tuple[int, ...]

    @property
    def k(self) -> int:
        """The number of actions (the size of the ``Discrete`` action space)."""
        return int(self.actions.shape[0])

    @property
    def n_bands(self) -> int:
        """The number of bands (codes per action)."""
        return int(self.actions.shape[1])

    @property
    def leave_index(self) -> int | None:
        """The index of the do-nothing action (every band 0, leave), or None where the set lacks it."""
        rows = np.flatnonzero(~self.actions.any(axis=1))
        return int(rows[0]) if rows.size else None

    def same_as(self, other: ActionSet) -> bool:
        """The same rows in the same order, for the same ``nvec``."""
        return self.nvec == other.nvec and np.array_equal(self.actions, other.actions)

    def lookup(self, indices) -> np.ndarray:
        """The env's actions of the ``Discrete`` actions ``indices`` (any shape; a scalar gives one row).

        Parameters
        ----------
        indices : int or array_like of int
            Indices in ``0 .. k - 1``.

        Returns
        -------
        numpy.ndarray
            int64 of shape ``(*indices.shape, n_bands)``.
        """
        idx = np.asarray(indices)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            if not np.issubdtype(idx.dtype, np.floating) or not np.all(idx == np.round(idx)):
                raise ValueError(f"actions must be integers in 0..{self.k - 1}, got {indices!r}")
        idx = idx.astype(np.int64)
        bad = (idx < 0) | (idx >= self.k)
        if np.any(bad):
            raise ValueError(
                f"actions must be integers in 0..{self.k - 1} (the action set), got {int(idx[bad].flat[0])}"
            )
        return self.actions[idx].copy()

    def to_json(self) -> dict[str, Any]:
        """The JSON object :meth:`save` writes (``format``, ``version``, ``n_bands``, ``nvec``, ``k``,
        ``actions``)."""
        return {
            "format": ACTION_SET_FORMAT,
            "version": ACTION_SET_VERSION,
            "n_bands": self.n_bands,
            "nvec": [int(x) for x in self.nvec],
            "k": self.k,
            "actions": [[int(x) for x in row] for row in self.actions],
        }

    def save(self, path) -> Path:
        """Write the table as JSON, atomically (one action per line)."""
        from tbi_env._io import atomic_write_text

        d = self.to_json()
        rows = ",\n  ".join(json.dumps(r) for r in d.pop("actions"))
        head = json.dumps(d)[:-1]  # the object without its closing brace
        return atomic_write_text(path, f'{head}, "actions": [\n  {rows}\n]}}\n')


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _nvec_list(nvec, name: str) -> list[int]:
    try:
        out = [int(x) for x in np.asarray(nvec).reshape(-1)]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: nvec must be a list of integers >= 1, got {nvec!r}") from None
    if not out or any(x < 1 for x in out):
        raise ValueError(f"{name}: nvec must be a non-empty list of integers >= 1, got {out}")
    return out


def parse_action_set(
    data: Any, nvec: Sequence[int] | None = None, *, name: str = "--action-set"
) -> ActionSet:
    """Check an action table read from JSON and return it as an :class:`ActionSet`.

    Parameters
    ----------
    data : object
        ``{"actions": [[...], ...]}`` (a k x n_bands list of integers; the ``action_set.json`` a run saves
        also carries ``nvec``, which must then equal ``nvec``), or a fitted report
        ``{"reduced_action_set": {"actions": [...]}}`` (``agents.fitted``'s ``report.json``).
    nvec : sequence of int, optional
        The env's ``MultiDiscrete`` sizes; ``None``: the ``nvec`` stated in ``data`` (a saved table).
    name : str
        The option or file named in the error messages.

    Raises
    ------
    ValueError
        Naming ``name``, the value and the valid range: not an object with ``actions``, not a k x n_bands
        list of integers with k >= 1, a code outside ``0 .. nvec[b] - 1``, an action given twice, or a
        stated ``nvec`` other than the env's.
    """
    if isinstance(data, Mapping) and "actions" not in data and "reduced_action_set" in data:
        data = data["reduced_action_set"]
        name = f"{name}: reduced_action_set"
    if not isinstance(data, Mapping) or "actions" not in data:
        got = f"keys {sorted(map(str, data))}" if isinstance(data, Mapping) else type(data).__name__
        raise ValueError(
            f'{name} must be a JSON object {{"actions": [[...], ...]}} or a fitted report with '
            f'{{"reduced_action_set": {{"actions": ...}}}}, got {got}'
        )
    stated = data.get("nvec")
    if stated is not None:
        stated = _nvec_list(stated, name)
    if nvec is None:
        if stated is None:
            raise ValueError(
                f"{name}: states no nvec, which is needed to check the actions: give the action_set.json "
                "a run saved (it states the env's nvec)"
            )
        want = stated
    else:
        want = _nvec_list(nvec, name)
        if stated is not None and stated != want:
            raise ValueError(
                f"{name}: the actions are for MultiDiscrete({stated}), the env's actions are "
                f"MultiDiscrete({want}) (other env_kwargs?)"
            )
    rows = data["actions"]
    n = len(want)
    shape = f"a k x {n} list of integers (k >= 1 actions of {n} bands)"
    if not isinstance(rows, list) or not rows:
        raise ValueError(f"{name}: actions must be {shape}, got {rows!r:.80}")
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != n or not all(_is_int(x) for x in row):
            raise ValueError(
                f"{name}: actions[{i}] = {row!r:.80} is not a list of {n} integers; actions must be {shape}"
            )
    a = np.asarray(rows, dtype=np.int64)
    hi = np.asarray(want, dtype=np.int64)
    bad = np.flatnonzero(np.any((a < 0) | (a >= hi[None, :]), axis=1))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name}: actions[{i}] = {a[i].tolist()} is outside the env's MultiDiscrete({want}) "
            f"(codes 0..nvec-1 per band)"
        )
    seen: dict[tuple[int, ...], int] = {}
    for i, row in enumerate(map(tuple, a.tolist())):
        if row in seen:
            raise ValueError(
                f"{name}: actions[{i}] = {list(row)} repeats actions[{seen[row]}]; the actions must be "
                "distinct"
            )
        seen[row] = i
    a.setflags(write=False)
    return ActionSet(actions=a, nvec=tuple(want))


def load_action_set(path, nvec: Sequence[int] | None = None, *, name: str = "--action-set") -> ActionSet:
    """Read and check an action-set JSON file (:func:`parse_action_set`; plain JSON, nothing executed).

    Parameters
    ----------
    path : path
        The JSON file.
    nvec : sequence of int, optional
        The env's ``MultiDiscrete`` sizes (``None``: those the file states, as a saved
        ``action_set.json`` does).
    name : str
        The option named in the error messages.
    """
    from agents.model_files import read_text_file

    where = f"{name} {str(Path(path))!r}"
    text = read_text_file(path, name=name, kind="JSON", max_bytes=MAX_FILE_BYTES)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return parse_action_set(data, nvec, name=where)


def action_set_next_to(model_path) -> Path | None:
    """The action table saved with a model: ``action_set.json`` in the model's folder, or None."""
    p = Path(model_path).parent / ACTION_SET_FILE
    return p if p.is_file() else None
