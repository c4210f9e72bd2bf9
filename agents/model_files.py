"""Saved PPO runs: checking a model zip without loading it, and a safe format of normalisation statistics.

**Model zips and ``.pkl`` files execute code when loaded.** A stable-baselines3 model zip holds pickled
objects (spaces, schedules) that ``PPO.load`` unpickles, and SB3's ``vecnormalize.pkl`` is a pickle of the
whole ``VecNormalize`` wrapper: loading either runs whatever code the file's author put in it, so load only
files you trust. This module never unpickles anything:

- :func:`check_model_zip` reads only the JSON part of a model zip (``data``) and its file list, to refuse a
  file that is not a model, or a model of other spaces, before anything is evaluated or written;
- :class:`NormalizationStats` is the running mean / variance / count of the observations and returns,
  with the clip values and epsilon, as plain JSON (``vecnormalize.json`` next to a final model,
  ``<prefix>_vecnormalize_<n>_steps.json`` next to a checkpoint): what ``train.py`` writes and what
  :class:`agents.evaluation.SB3Policy` and ``--resume`` read;
- :func:`load_pickled_vecnormalize` reads a legacy ``vecnormalize.pkl`` — only when the user names it or
  asks for it explicitly (``--allow-pickle``), since it unpickles the file.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "STATS_FORMAT",
    "STATS_VERSION",
    "NormalizationStats",
    "RunningStats",
    "atomic_write_text",
    "atomic_path",
    "check_model_zip",
    "load_pickled_vecnormalize",
    "load_stats",
    "pickle_next_to",
    "stats_next_to",
]

STATS_FORMAT = "tbi-env/vecnormalize"
"""The ``format`` field of a statistics file."""
STATS_VERSION = 1
"""The ``version`` field of a statistics file."""

MAX_DATA_BYTES = 64 * 2**20
"""The most bytes the JSON ``data`` entry of a model zip may have (it is a few kB)."""

PICKLE_WARNING = "a .pkl file is a pickle and executes code when loaded: load only files you trust"


# --------------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------------
from tbi_env._io import atomic_path, atomic_write_text  # noqa: E402  (re-exported)


# --------------------------------------------------------------------------------------------------
# Model zips
# --------------------------------------------------------------------------------------------------
def read_text_file(path, *, name: str, kind: str, max_bytes: int | None = None) -> str:
    """The UTF-8 text of a small input file, or a ValueError naming the option, the file and the problem.

    Parameters
    ----------
    path : path
        The file.
    name : str
        The option or argument named in the errors (``"--action-set"``, ``"hyperparams"``).
    kind : str
        What the file should be (``"JSON"``, ``"YAML"``), for the error on a folder.
    max_bytes : int, optional
        Refuse a larger file (before reading it).
    """
    p = Path(path)
    where = f"{name} {str(p)!r}"
    if not p.exists():
        raise ValueError(f"{name}: no such file {str(p)!r}")
    if not p.is_file():
        raise ValueError(f"{where} is a folder, not a {kind} file")
    if max_bytes is not None:
        size = p.stat().st_size
        if size > max_bytes:
            raise ValueError(f"{where} has {size} bytes (at most {max_bytes})")
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{where} is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ValueError(f"{where} cannot be read ({exc.strerror})") from None


def _shape_of(field: Any) -> tuple[int, ...] | None:
    try:
        return tuple(int(x) for x in json.loads(str(field)))
    except (ValueError, TypeError):
        return None


def check_model_zip(path, *, name: str = "model") -> dict[str, Any]:
    """Check that ``path`` is a stable-baselines3 model zip, without loading (unpickling) it.

    Parameters
    ----------
    path : path
        The ``.zip`` written by ``model.save``.
    name : str
        The option or parameter named in the error messages (e.g. ``"--ppo"``).

    Returns
    -------
    dict
        ``num_timesteps``, ``n_envs``, ``obs_shape`` (tuple or None), ``nvec`` (list of int or None,
        the ``MultiDiscrete`` action sizes) and ``n_actions`` (int or None: ``k`` of a ``Discrete(k)``
        action space, as ``train.py --action-set`` trains), read from the zip's JSON part.

    Raises
    ------
    ValueError
        When the file is missing, a folder, not a zip, or a zip without the model's ``data`` (JSON) and
        ``policy.pth`` entries.
    """
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{name}: no saved model at {str(p)!r}")
    if not p.is_file():
        raise ValueError(f"{name}: {str(p)!r} is a folder, not a saved model (.zip)")
    if not zipfile.is_zipfile(p):
        raise ValueError(f"{name}: {str(p)!r} is not a zip file (a stable-baselines3 model.save() .zip)")
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            missing = [n for n in ("data", "policy.pth") if n not in names]
            if missing:
                raise ValueError(
                    f"{name}: {str(p)!r} is a zip but not a stable-baselines3 model (no {missing} entry)"
                )
            size = z.getinfo("data").file_size
            if size > MAX_DATA_BYTES:
                raise ValueError(
                    f"{name}: {str(p)!r}: the model's data entry has {size} bytes (at most {MAX_DATA_BYTES})"
                )
            data = json.loads(z.read("data").decode("utf-8"))
    except (zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError, OSError) as exc:
        raise ValueError(f"{name}: {str(p)!r} is not a readable stable-baselines3 model: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{name}: {str(p)!r}: the model's data entry is not a JSON object")
    obs = data.get("observation_space") or {}
    act = data.get("action_space") or {}
    nvec = None
    if isinstance(act, dict) and "nvec" in act:
        try:
            nvec = [int(x) for x in re.findall(r"-?\d+", str(act["nvec"]))]
        except ValueError:  # pragma: no cover - digits only
            nvec = None
    n_actions = None
    if (
        isinstance(act, dict)
        and "nvec" not in act
        and "spaces.discrete.Discrete" in str(act.get(":type:", ""))
    ):
        try:
            n_actions = int(str(act.get("n")))
        except ValueError:
            raise ValueError(f"{name}: {str(p)!r}: the model's Discrete action space has no size n") from None
    try:
        num_timesteps = int(data.get("num_timesteps", 0))
        n_envs = int(data.get("n_envs", 1))
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: {str(p)!r}: num_timesteps / n_envs of the model are not integers"
        ) from None
    return {
        "num_timesteps": num_timesteps,
        "n_envs": n_envs,
        "obs_shape": _shape_of(obs.get("_shape")) if isinstance(obs, dict) else None,
        "nvec": nvec,
        "n_actions": n_actions,
    }


# --------------------------------------------------------------------------------------------------
# Normalisation statistics
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, eq=False)
class RunningStats:
    """Running mean and variance of a quantity (SB3's ``RunningMeanStd``).

    Attributes
    ----------
    mean, var : numpy.ndarray
        Per-component mean and variance (units of the quantity and their square; float64).
    count : float
        The (pseudo-)count of samples behind them (SB3 starts it at epsilon).
    """

    mean: np.ndarray
    var: np.ndarray
    count: float

    def to_json(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": float(self.count)}

    @classmethod
    def from_json(cls, d: Any, where: str) -> RunningStats:
        if not isinstance(d, Mapping) or set(d) != {"mean", "var", "count"}:
            raise ValueError(f"{where} must be an object with exactly mean, var and count")
        try:
            mean = np.asarray(d["mean"], dtype=np.float64)
            var = np.asarray(d["var"], dtype=np.float64)
            count = float(d["count"])
        except (TypeError, ValueError):
            raise ValueError(f"{where}: mean, var and count must be numbers") from None
        if mean.shape != var.shape:
            raise ValueError(f"{where}: mean {mean.shape} and var {var.shape} differ in shape")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
            raise ValueError(f"{where}: mean must be finite and var finite and >= 0")
        if not (math.isfinite(count) and count > 0):
            raise ValueError(f"{where}: count must be a finite number > 0, got {count!r}")
        return cls(mean=mean, var=var, count=count)

    @classmethod
    def from_rms(cls, rms) -> RunningStats:
        return cls(
            mean=np.array(rms.mean, dtype=np.float64),
            var=np.array(rms.var, dtype=np.float64),
            count=float(rms.count),
        )

    def copy_into(self, rms) -> None:
        """Set an SB3 ``RunningMeanStd`` to these statistics."""
        rms.mean = np.array(self.mean, dtype=np.float64)
        rms.var = np.array(self.var, dtype=np.float64)
        rms.count = float(self.count)


_BOOL_KEYS = ("norm_obs", "norm_reward")
_POS_KEYS = ("clip_obs", "clip_reward", "epsilon")


@dataclass(frozen=True, kw_only=True, eq=False)
class NormalizationStats:
    """What ``VecNormalize`` needs to normalise as it did in training, in a safe (JSON) form.

    Attributes
    ----------
    norm_obs, norm_reward : bool
        Whether observations / rewards are normalised.
    clip_obs, clip_reward : float
        Clip of the normalised observations / rewards (dimensionless, > 0).
    epsilon : float
        Added to the variance before the square root (> 0).
    gamma : float
        Discount of the return whose variance scales the rewards (0 .. 1).
    obs_rms : RunningStats or None
        Observation statistics (shape of one observation); None where observations are not normalised
        (SB3 keeps none then).
    ret_rms : RunningStats
        Return statistics (shape ``()``).
    """

    norm_obs: bool
    norm_reward: bool
    clip_obs: float
    clip_reward: float
    epsilon: float
    gamma: float
    obs_rms: RunningStats | None
    ret_rms: RunningStats

    # ---- conversion ---------------------------------------------------------------------------------
    @classmethod
    def from_vecnormalize(cls, venv) -> NormalizationStats:
        """The statistics of an SB3 ``VecNormalize`` (Box observations only)."""
        d = vars(venv)  # the instance's own attributes (an unpickled VecNormalize has no venv to search)
        obs_rms = d.get("obs_rms")
        if isinstance(obs_rms, dict):
            raise ValueError("NormalizationStats: dict observation spaces are not supported")
        return cls(
            norm_obs=bool(d["norm_obs"]),
            norm_reward=bool(d["norm_reward"]),
            clip_obs=float(d["clip_obs"]),
            clip_reward=float(d["clip_reward"]),
            epsilon=float(d["epsilon"]),
            gamma=float(d["gamma"]),
            obs_rms=None if obs_rms is None else RunningStats.from_rms(obs_rms),
            ret_rms=RunningStats.from_rms(d["ret_rms"]),
        )

    @property
    def obs_shape(self) -> tuple[int, ...] | None:
        """Shape of the observations of ``obs_rms`` (None without observation statistics)."""
        return None if self.obs_rms is None else tuple(self.obs_rms.mean.shape)

    def apply_to(self, venv) -> None:
        """Set an SB3 ``VecNormalize`` (built over the same spaces) to these statistics and settings."""
        target = getattr(venv, "obs_rms", None)
        if (self.obs_rms is None) != (target is None):
            raise ValueError(
                f"normalisation statistics: norm_obs={self.norm_obs}, the env's VecNormalize has "
                f"norm_obs={bool(venv.norm_obs)}"
            )
        if target is not None and tuple(np.shape(target.mean)) != self.obs_shape:
            raise ValueError(
                f"normalisation statistics: observations of shape {self.obs_shape}, "
                f"the env's are {tuple(np.shape(target.mean))}"
            )
        venv.norm_obs, venv.norm_reward = self.norm_obs, self.norm_reward
        venv.clip_obs, venv.clip_reward = self.clip_obs, self.clip_reward
        venv.epsilon, venv.gamma = self.epsilon, self.gamma
        if target is not None:
            self.obs_rms.copy_into(target)
        self.ret_rms.copy_into(venv.ret_rms)

    def normalize_obs(self, obs) -> np.ndarray:
        """Observations as ``VecNormalize.normalize_obs`` gives them (float32; unchanged without norm_obs)."""
        obs = np.asarray(obs, dtype=np.float32)
        if not self.norm_obs or self.obs_rms is None:
            return obs
        rms = self.obs_rms
        return np.clip(
            (obs - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip_obs, self.clip_obs
        ).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": STATS_FORMAT,
            "version": STATS_VERSION,
            "norm_obs": self.norm_obs,
            "norm_reward": self.norm_reward,
            "clip_obs": self.clip_obs,
            "clip_reward": self.clip_reward,
            "epsilon": self.epsilon,
            "gamma": self.gamma,
            "obs_rms": None if self.obs_rms is None else self.obs_rms.to_json(),
            "ret_rms": self.ret_rms.to_json(),
        }

    @classmethod
    def from_json(cls, d: Any, source: str = "statistics") -> NormalizationStats:
        """Validate and convert a dict of :meth:`to_json` (errors name ``source`` and the field)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"{source}: not a JSON object")
        if d.get("format") != STATS_FORMAT or d.get("version") != STATS_VERSION:
            raise ValueError(
                f"{source}: not a normalisation-statistics file (format {d.get('format')!r} version "
                f"{d.get('version')!r}; expected {STATS_FORMAT!r} version {STATS_VERSION})"
            )
        expected = {"format", "version", "gamma", "obs_rms", "ret_rms", *_BOOL_KEYS, *_POS_KEYS}
        missing, extra = sorted(expected - set(d)), sorted(set(d) - expected)
        if missing or extra:
            raise ValueError(f"{source}: missing fields {missing}, unknown fields {extra}")
        for k in _BOOL_KEYS:
            if not isinstance(d[k], bool):
                raise ValueError(f"{source}: {k} must be true or false, got {d[k]!r}")
        for k in _POS_KEYS:
            v = d[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{source}: {k} must be a finite number > 0, got {v!r}")
        g = d["gamma"]
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0 <= g <= 1:
            raise ValueError(f"{source}: gamma must be a number in [0, 1], got {g!r}")
        if d["norm_obs"] and d["obs_rms"] is None:
            raise ValueError(f"{source}: norm_obs is true but obs_rms is null")
        ret = RunningStats.from_json(d["ret_rms"], f"{source}: ret_rms")
        if ret.mean.shape != ():
            raise ValueError(f"{source}: ret_rms must hold one mean and one var (scalars)")
        return cls(
            norm_obs=d["norm_obs"],
            norm_reward=d["norm_reward"],
            clip_obs=float(d["clip_obs"]),
            clip_reward=float(d["clip_reward"]),
            epsilon=float(d["epsilon"]),
            gamma=float(g),
            obs_rms=None
            if d["obs_rms"] is None
            else RunningStats.from_json(d["obs_rms"], f"{source}: obs_rms"),
            ret_rms=ret,
        )

    def save(self, path) -> Path:
        """Write the statistics as JSON, atomically (floats written exactly: ``repr`` round-trips)."""
        return atomic_write_text(path, json.dumps(self.to_json(), indent=1) + "\n")


def load_stats(path) -> NormalizationStats:
    """Read a statistics file written by :meth:`NormalizationStats.save` (plain JSON, nothing executed)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"normalisation statistics: no file {str(p)!r}")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"normalisation statistics {str(p)!r}: not valid JSON ({exc})") from None
    return NormalizationStats.from_json(d, source=f"normalisation statistics {str(p)!r}")


def load_pickled_vecnormalize(path) -> NormalizationStats:
    """Read a legacy SB3 ``vecnormalize.pkl`` — **this unpickles the file**, which executes code.

    Call it only for a file the user named or explicitly allowed (``--allow-pickle``), and only for files
    you trust. Returns the statistics in the safe form (write them with :meth:`NormalizationStats.save`
    to stop needing the pickle).
    """
    import pickle

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"vecnormalize: no file {str(p)!r}")
    with open(p, "rb") as fh:
        try:
            vec = pickle.load(fh)  # noqa: S301 (explicitly requested by the user; see the docstring)
        except Exception as exc:  # a broken or foreign pickle: any exception type
            raise ValueError(f"vecnormalize {str(p)!r}: not a readable VecNormalize pickle ({exc})") from None
    needed = ("obs_rms", "ret_rms", "norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "gamma")
    attrs = getattr(vec, "__dict__", None)
    if not isinstance(attrs, dict) or not all(a in attrs for a in needed if a != "obs_rms"):
        raise ValueError(f"vecnormalize {str(p)!r}: the pickle is not a VecNormalize")
    try:
        return NormalizationStats.from_vecnormalize(vec)
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"vecnormalize {str(p)!r}: unreadable statistics ({exc})") from None


def _stats_names(model_path: Path, suffix: str) -> list[Path]:
    m = re.fullmatch(r"(.*)_(\d+)_steps", model_path.stem)
    out = []
    if m:
        out.append(model_path.parent / f"{m.group(1)}_vecnormalize_{m.group(2)}_steps{suffix}")
    out.append(model_path.parent / f"vecnormalize{suffix}")
    return out


def stats_next_to(model_path) -> Path | None:
    """The JSON statistics saved with a model: ``<prefix>_vecnormalize_<n>_steps.json`` next to a
    ``<prefix>_<n>_steps.zip`` checkpoint, else ``vecnormalize.json`` in the model's folder; or None."""
    return next((c for c in _stats_names(Path(model_path), ".json") if c.is_file()), None)


def pickle_next_to(model_path) -> Path | None:
    """A legacy SB3 statistics pickle next to a model (the ``.pkl`` names of :func:`stats_next_to`)."""
    return next((c for c in _stats_names(Path(model_path), ".pkl") if c.is_file()), None)
