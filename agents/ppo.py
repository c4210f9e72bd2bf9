"""Helpers for training PPO (stable-baselines3) on ``tbi_env/TrackMaintenance-v0`` (used by ``train.py``).

- :func:`load_hyperparams` reads an rl-zoo3 style YAML file (one entry per env id).
- :func:`make_vec_env` builds the monitored training vec env: by default the native vector env through the
  SB3 adapter (:class:`agents.vec_env.NativeVecEnv`: one batched solve per step), or ``SubprocVecEnv`` (one
  thread per worker) / ``DummyVecEnv``.
- :class:`FixedScenarioCycle` makes an env whose every ``reset()`` is the next fixed scenario of a split
  (the validation scenarios for the ``EvalCallback``: the same passages at every evaluation, not random
  resets).
- :class:`InfoTermsCallback` logs the reward terms and physical outcomes to TensorBoard.
- :class:`TqdmCallback` is the progress bar (SB3's own needs ``rich``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from agents.evaluation import ENV_ID
from tbi_env._threads import single_threaded
from tbi_env.envs.reward import REWARD_TERMS

__all__ = [
    "INFO_KEYWORDS",
    "VEC_ENV_KINDS",
    "SUPPORTED_KEYS",
    "FixedScenarioCycle",
    "InfoTermsCallback",
    "TqdmCallback",
    "load_hyperparams",
    "make_env_fn",
    "make_eval_vec_env",
    "make_vec_env",
    "parse_hyperparams",
    "safe_literal",
    "set_leave_prior",
]

#: info keys recorded at the end of each episode (Monitor ``info_keywords`` and TensorBoard).
INFO_KEYWORDS = (
    *REWARD_TERMS,  # the default reward's terms, reward_<name> (tbi_env.envs.reward)
    "maintenance_cost_eur",
    "carbody_acceleration_max",
    "unloading_ratio_max",
    "contact_lost",
)

#: rl-zoo3 keys understood by train.py (the rest of an entry goes to the PPO constructor).
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "monitor_kwargs", "policy_kwargs")
UNSUPPORTED_ZOO_KEYS = ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback", "normalize_kwargs")
PPO_KEYS = (
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "clip_range_vf",
    "normalize_advantage",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "use_sde",
    "sde_sample_freq",
    "target_kl",
    "stats_window_size",
)
SUPPORTED_KEYS = ZOO_KEYS + PPO_KEYS

#: the most envs (training workers / lanes) a run may use
MAX_ENVS = 256

#: vec-env kinds of :func:`make_vec_env` / :func:`make_eval_vec_env` (the first is the default)
VEC_ENV_KINDS = ("native", "subproc", "dummy")


def _vec_env_kind(vec_env: str | None, subproc: bool | None) -> str:
    """``vec_env`` if given, else the legacy ``subproc`` flag (True: subproc, False: dummy), else native."""
    if vec_env is None:
        vec_env = VEC_ENV_KINDS[0] if subproc is None else ("subproc" if subproc else "dummy")
    if vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {VEC_ENV_KINDS}, got {vec_env!r}")
    return vec_env


# --------------------------------------------------------------------------------------------------
# Hyperparameters (rl-zoo3 format)
# --------------------------------------------------------------------------------------------------
def _linear_schedule(initial: float):
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    schedule.initial_value = initial  # type: ignore[attr-defined]
    return schedule


#: activation functions a ``policy_kwargs`` string may name as ``nn.<Name>`` (torch.nn classes)
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus", "Mish")

#: the most characters a hyperparameter string may have (they are short expressions)
MAX_EXPRESSION_CHARS = 2000


def safe_literal(text: str, *, key: str) -> Any:
    """The value of a hyperparameter string, by a safe parser of literals and ``dict(...)`` calls.

    Accepts what rl-zoo3 files write in ``policy_kwargs`` / ``normalize``: numbers, strings, ``True``,
    ``False``, ``None``, lists, tuples, ``{...}`` dicts, ``dict(key=value, ...)`` calls and the activation
    classes ``nn.ReLU``, ``nn.Tanh``, ... (:data:`ACTIVATIONS`). Nothing is evaluated: the text is parsed
    with :mod:`ast` and only these node types are turned into values (no ``eval``, no names, no other calls
    or attributes).

    Raises
    ------
    ValueError
        Naming ``key`` and what in the text is not allowed.
    """
    import ast

    if not isinstance(text, str):
        raise TypeError(f"{key} must be a string, got {type(text).__name__}")
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ValueError(f"{key}: the expression has {len(text)} characters; at most {MAX_EXPRESSION_CHARS}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise ValueError(f"{key}: {text!r} is not a valid expression ({type(exc).__name__})") from None

    def bad(node, what: str):
        seg = ast.get_source_segment(text.strip(), node) or type(node).__name__
        return ValueError(
            f"{key}: {what} {seg!r} is not allowed in {text!r} (only literals, dict(...) and "
            f"nn.<activation> for {', '.join(ACTIVATIONS)})"
        )

    def value(node, depth: int = 0):
        if depth > 20:
            raise ValueError(f"{key}: {text!r} is nested too deeply")
        if isinstance(node, ast.Constant):
            if isinstance(node.value, (bool, int, float, str)) or node.value is None:
                return node.value
            raise bad(node, "the constant")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = value(node.operand, depth + 1)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise bad(node, "the sign of a non-number")
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.List):
            return [value(e, depth + 1) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(value(e, depth + 1) for e in node.elts)
        if isinstance(node, ast.Dict):
            out = {}
            for k, v in zip(node.keys, node.values, strict=True):
                if k is None:
                    raise bad(v, "the ** unpacking")
                kk = value(k, depth + 1)
                if not isinstance(kk, str):
                    raise bad(k, "the non-string key")
                out[kk] = value(v, depth + 1)
            return out
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
                raise bad(node.func, "the call of")
            if node.args:
                raise bad(node, "dict() with positional arguments")
            out = {}
            for kw in node.keywords:
                if kw.arg is None:
                    raise bad(kw.value, "the ** unpacking")
                out[kw.arg] = value(kw.value, depth + 1)
            return out
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id == "nn" and node.attr in ACTIVATIONS:
                import torch.nn as nn

                return getattr(nn, node.attr)
            raise bad(node, "the attribute")
        if isinstance(node, ast.Name):
            raise bad(node, "the name")
        raise bad(node, "the expression")

    return value(tree.body)


def _fail(key: str, what: str, v: Any) -> ValueError:
    return ValueError(f"hyperparameters: {key} must be {what}, got {v!r}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_int(key: str, v: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise _fail(key, f"an integer {rng}", v)
    return v


def _check_float(key: str, v: Any, *, lo: float, hi: float = math.inf, lo_open: bool = False) -> float:
    ok = _is_number(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        right = "]" if math.isfinite(hi) else ")"
        hi_s = f"{hi:g}" if math.isfinite(hi) else "inf"
        raise _fail(key, f"a finite number in {left}{lo:g}, {hi_s}{right}", v)
    return float(v)


def _check_schedule(key: str, v: Any):
    """A positive number, or ``'lin_<positive number>'`` (a linear schedule from that value to 0)."""
    if isinstance(v, str):
        head, _, num = v.partition("_")
        try:
            x = float(num) if head == "lin" else math.nan
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            raise _fail(key, "a number > 0 or 'lin_<number > 0>' (e.g. 'lin_3e-3')", v)
        return _linear_schedule(x)
    return _check_float(key, v, lo=0.0, lo_open=True)


def _check_bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise _fail(key, "true or false", v)
    return v


def _check_net_arch(v: Any) -> Any:
    def layers(x, where):
        if not isinstance(x, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096 for n in x
        ):
            raise _fail(where, "a list of layer sizes (integers in 1..4096)", x)
        return x

    if isinstance(v, dict):
        if not v or set(v) - {"pi", "vf"}:
            raise _fail("policy_kwargs.net_arch", "a list of layer sizes or dict(pi=[...], vf=[...])", v)
        return {k: layers(x, f"policy_kwargs.net_arch.{k}") for k, x in v.items()}
    return layers(v, "policy_kwargs.net_arch")


#: policy_kwargs keys understood (ActorCriticPolicy arguments that take plain values)
POLICY_KWARGS_KEYS = (
    "net_arch",
    "activation_fn",
    "ortho_init",
    "log_std_init",
    "share_features_extractor",
    "normalize_images",
    "optimizer_kwargs",
)

#: keys of a ``normalize`` dict (VecNormalize arguments; ``gamma`` is the PPO one)
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon")


def _check_policy_kwargs(v: Any) -> dict[str, Any] | None:
    if v is None:
        return None
    if isinstance(v, str):
        v = safe_literal(v, key="hyperparameters: policy_kwargs")
    if not isinstance(v, Mapping):
        raise _fail("policy_kwargs", 'a dict (or a string such as "dict(net_arch=[64, 64])")', v)
    v = dict(v)
    unknown = [k for k in v if k not in POLICY_KWARGS_KEYS]
    if unknown:
        raise ValueError(
            f"hyperparameters: policy_kwargs: unknown or unsupported key(s) {unknown}; "
            f"supported: {list(POLICY_KWARGS_KEYS)}"
        )
    if "net_arch" in v:
        v["net_arch"] = _check_net_arch(v["net_arch"])
    if "activation_fn" in v and not (
        isinstance(v["activation_fn"], type) and v["activation_fn"].__name__ in ACTIVATIONS
    ):
        raise _fail(
            "policy_kwargs.activation_fn", f"one of nn.{', nn.'.join(ACTIVATIONS)}", v["activation_fn"]
        )
    for k in ("ortho_init", "share_features_extractor", "normalize_images"):
        if k in v:
            _check_bool(f"policy_kwargs.{k}", v[k])
    if "log_std_init" in v:
        _check_float("policy_kwargs.log_std_init", v["log_std_init"], lo=-math.inf)
    if "optimizer_kwargs" in v:
        ok = v["optimizer_kwargs"]
        if not isinstance(ok, Mapping) or not all(isinstance(x, (int, float, bool)) for x in ok.values()):
            raise _fail("policy_kwargs.optimizer_kwargs", "a dict of numbers (e.g. dict(eps=1e-5))", ok)
    return v


def _check_normalize(v: Any) -> dict[str, Any] | None:
    if isinstance(v, str):
        v = safe_literal(v, key="hyperparameters: normalize")
    if v is True:
        return {"norm_obs": True, "norm_reward": True}
    if v is False or v is None:
        return None
    if not isinstance(v, Mapping):
        raise _fail("normalize", "true, false or a dict of " + ", ".join(NORMALIZE_KEYS), v)
    v = dict(v)
    unknown = [k for k in v if k not in NORMALIZE_KEYS]
    if unknown:
        raise ValueError(
            f"hyperparameters: normalize: unknown key(s) {unknown}; supported: {list(NORMALIZE_KEYS)}"
        )
    for k in ("norm_obs", "norm_reward"):
        if k in v:
            _check_bool(f"normalize.{k}", v[k])
    for k in ("clip_obs", "clip_reward", "epsilon"):
        if k in v:
            _check_float(f"normalize.{k}", v[k], lo=0.0, lo_open=True)
    return v


def _check_monitor_kwargs(v: Any) -> dict[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, Mapping) or set(v) - {"info_keywords"}:
        raise _fail("monitor_kwargs", "a dict with the single key info_keywords", v)
    kws = v.get("info_keywords", list(INFO_KEYWORDS))
    if (
        not isinstance(kws, (list, tuple))
        or not all(isinstance(k, str) and k for k in kws)
        or len(set(kws)) != len(kws)
    ):
        raise _fail("monitor_kwargs.info_keywords", "a list of distinct info keys (strings)", kws)
    return {"info_keywords": list(kws)}


def parse_hyperparams(entry: Mapping[str, Any]) -> dict[str, Any]:
    """Check one rl-zoo3 entry and turn it into ``{"zoo": {...}, "ppo": {...}}`` (schedules, dicts resolved).

    Every key must be known (:data:`SUPPORTED_KEYS`) and every value valid — the errors name the key, the
    value and what is valid — so that ``train.py`` refuses a bad file before it writes anything.
    ``lin_<v>`` strings for ``learning_rate`` / ``clip_range`` become linear schedules (rl-zoo3);
    ``policy_kwargs`` and ``normalize`` may be strings such as ``"dict(net_arch=[64, 64])"``, read by
    :func:`safe_literal` (a parser of literals and ``dict(...)``: nothing is evaluated).
    """
    if not isinstance(entry, Mapping):
        raise TypeError(f"hyperparameter entry must be a mapping, got {type(entry).__name__}")
    bad = [k for k in entry if k in UNSUPPORTED_ZOO_KEYS]
    if bad:
        raise ValueError(
            f"hyperparameters: key(s) {bad} are not supported by train.py; supported: {list(SUPPORTED_KEYS)}"
        )
    unknown = [k for k in entry if k not in SUPPORTED_KEYS]
    if unknown:
        raise ValueError(f"hyperparameters: unknown key(s) {unknown}; supported: {list(SUPPORTED_KEYS)}")
    zoo = {k: entry[k] for k in ZOO_KEYS if k in entry}
    ppo = {k: entry[k] for k in PPO_KEYS if k in entry}
    # --- the rl-zoo3 part
    if "n_envs" in zoo:
        _check_int("n_envs", zoo["n_envs"], 1, MAX_ENVS)
    if "n_timesteps" in zoo:
        v = zoo["n_timesteps"]
        if not _is_number(v) or v != int(v) or not 1 <= v <= 10**9:
            raise _fail("n_timesteps", "a whole number in 1..1e9", v)
        zoo["n_timesteps"] = int(v)
    if "policy" in zoo and zoo["policy"] != "MlpPolicy":
        raise _fail("policy", "'MlpPolicy' (the observations are a flat vector)", zoo["policy"])
    if "env_kwargs" in zoo:
        ek = zoo["env_kwargs"]
        if ek is not None and (not isinstance(ek, Mapping) or not all(isinstance(k, str) for k in ek)):
            raise _fail("env_kwargs", "a dict of env arguments", ek)
    if "monitor_kwargs" in zoo:
        zoo["monitor_kwargs"] = _check_monitor_kwargs(zoo["monitor_kwargs"])
    if "policy_kwargs" in zoo:
        zoo["policy_kwargs"] = _check_policy_kwargs(zoo["policy_kwargs"])
    zoo["normalize"] = _check_normalize(zoo.get("normalize", False))
    # --- the PPO constructor's part
    for key in ("learning_rate", "clip_range"):
        if key in ppo:
            ppo[key] = _check_schedule(key, ppo[key])
    for key, lo in (("n_steps", 1), ("n_epochs", 1), ("batch_size", 2), ("stats_window_size", 1)):
        if key in ppo:
            _check_int(key, ppo[key], lo, 10**7)
    if "sde_sample_freq" in ppo:
        _check_int("sde_sample_freq", ppo["sde_sample_freq"], -1)
    for key in ("gamma", "gae_lambda"):
        if key in ppo:
            ppo[key] = _check_float(key, ppo[key], lo=0.0, hi=1.0)
    for key in ("ent_coef", "vf_coef"):
        if key in ppo:
            ppo[key] = _check_float(key, ppo[key], lo=0.0)
    if "max_grad_norm" in ppo:
        ppo["max_grad_norm"] = _check_float("max_grad_norm", ppo["max_grad_norm"], lo=0.0, lo_open=True)
    for key in ("clip_range_vf", "target_kl"):
        if ppo.get(key) is not None:
            ppo[key] = _check_float(key, ppo[key], lo=0.0, lo_open=True)
    if "normalize_advantage" in ppo:
        _check_bool("normalize_advantage", ppo["normalize_advantage"])
    if "use_sde" in ppo and _check_bool("use_sde", ppo["use_sde"]):
        raise _fail("use_sde", "false (gSDE needs continuous actions; the actions are MultiDiscrete)", True)
    n_envs = zoo.get("n_envs", 2)
    if "n_steps" in ppo and ppo["n_steps"] * n_envs < 2:
        raise ValueError(
            f"hyperparameters: n_steps * n_envs must be >= 2 (a rollout of one step), got "
            f"{ppo['n_steps']} * {n_envs}"
        )
    if "batch_size" in ppo and ppo["batch_size"] > ppo.get("n_steps", 2048) * n_envs:
        raise ValueError(
            f"hyperparameters: batch_size {ppo['batch_size']} is larger than a rollout "
            f"(n_steps {ppo.get('n_steps', 2048)} x n_envs {n_envs})"
        )
    return {"zoo": zoo, "ppo": ppo}


def load_hyperparams(path, env_id: str = ENV_ID) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read an rl-zoo3 style YAML file (``yaml.safe_load``); return ``(raw_entry, parsed)`` for ``env_id``.

    Raises ``ValueError`` naming the file for a missing file, a folder, a file that is not UTF-8 or not
    YAML, a file without a mapping for ``env_id``, and every bad key or value (:func:`parse_hyperparams`).
    """
    import yaml

    from agents.model_files import read_text_file

    path = Path(path)
    where = f"hyperparams {str(path)!r}"
    text = read_text_file(path, name="hyperparams", kind="YAML")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = "" if mark is None else f" at line {mark.line + 1}, column {mark.column + 1}"
        raise ValueError(f"{where} is not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{where} must map env ids to entries, got a {type(data).__name__}")
    if env_id not in data:
        raise ValueError(f"{where} has no entry for {env_id!r} (entries: {sorted(map(str, data))})")
    if not isinstance(data[env_id], dict):
        raise ValueError(f"{where}: the entry {env_id!r} must be a mapping, got {data[env_id]!r}")
    raw = dict(data[env_id])
    try:
        return raw, parse_hyperparams(raw)
    except (ValueError, TypeError) as exc:
        raise type(exc)(f"{where}: {exc}") from None


# --------------------------------------------------------------------------------------------------
# Environments
# --------------------------------------------------------------------------------------------------
class FixedScenarioCycle(gymnasium.Wrapper):
    """Every ``reset()`` goes to the next scenario of a fixed list of one split (cycling).

    For the ``EvalCallback``: SB3's evaluation resets the env with no options, so without this wrapper it
    would draw fresh random (train) scenarios each time. With ``n_eval_episodes == len(scenarios)`` every
    evaluation covers exactly the same passages.
    """

    def __init__(self, env, scenarios: Sequence[int], split: str = "validation"):
        super().__init__(env)
        self.scenarios = [int(k) for k in scenarios]
        if not self.scenarios:
            raise ValueError("scenarios must not be empty")
        if split == "test":
            raise ValueError(
                "split: the test scenarios are for the benchmark only, not for training-time evaluation"
            )
        self.split = split
        self._next = 0

    def reset(self, *, seed=None, options=None):
        k = self.scenarios[self._next % len(self.scenarios)]
        self._next += 1
        opts = dict(options or {})
        opts.setdefault("scenario", k)
        opts.setdefault("split", self.split)
        return self.env.reset(seed=seed, options=opts)


class _EnvFactory:
    """Picklable env constructor for SubprocVecEnv workers."""

    def __init__(
        self, env_kwargs, info_keywords, monitor_path, scenarios=None, split="validation", append=False
    ):
        self.env_kwargs = dict(env_kwargs or {})
        self.info_keywords = tuple(info_keywords)
        self.monitor_path = monitor_path
        self.scenarios = scenarios
        self.split = split
        self.append = bool(append)

    def __call__(self):
        single_threaded(override=True)  # one thread per SubprocVecEnv worker
        from stable_baselines3.common.monitor import Monitor

        import tbi_env  # noqa: F401  (registration)

        env = gymnasium.make(ENV_ID, **self.env_kwargs)
        if self.scenarios is not None:
            env = FixedScenarioCycle(env, self.scenarios, self.split)
        from agents.vec_env import monitor_csv_start

        start = monitor_csv_start(self.monitor_path) if self.append else None
        env = Monitor(
            env,
            filename=self.monitor_path,
            info_keywords=self.info_keywords,
            override_existing=start is None,
        )
        if start is not None:  # continue the file's clock (column t: seconds since its t_start)
            env.t_start = start
        return env


def make_env_fn(env_kwargs=None, info_keywords=INFO_KEYWORDS, monitor_path=None):
    """A picklable callable that builds one monitored training env."""
    return _EnvFactory(env_kwargs, info_keywords, monitor_path)


def _monitor_path(monitor_dir, name: str) -> str | None:
    """``<monitor_dir>/<name>`` for a worker's Monitor CSV (the folder created), or None without a folder."""
    if monitor_dir is None:
        return None
    Path(monitor_dir).mkdir(parents=True, exist_ok=True)
    return str(Path(monitor_dir) / name)


def make_vec_env(
    n_envs: int = 2,
    *,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    monitor_dir=None,
    info_keywords: Sequence[str] = INFO_KEYWORDS,
    subproc: bool | None = None,
    vec_env: str | None = None,
    n_threads: int | None = None,
    monitor_append: bool = False,
):
    """Monitored training vec env of kind ``vec_env`` (default ``"native"``).

    ``"native"``: :class:`agents.vec_env.NativeVecEnv` (the native vector env, one batched solve of the
    ``n_envs`` passages per step on ``n_threads`` threads, Monitor records per env); ``"subproc"``:
    ``SubprocVecEnv`` (one BLAS thread per worker; ``DummyVecEnv`` for one env); ``"dummy"``:
    ``DummyVecEnv``. ``subproc=True/False`` is the older spelling of ``"subproc"`` / ``"dummy"``. All kinds
    give the same trajectories for the same ``seed``: env ``i`` is seeded with ``seed + i`` at the first
    reset (SB3 ``VecEnv.seed``); afterwards each reset draws a fresh train scenario from the env's
    ``np_random``. Monitor CSVs: ``<monitor_dir>/train_<i>.monitor.csv`` for every kind
    (``monitor_append``: rows appended to existing files, as ``train.py --resume`` does).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kind = _vec_env_kind(vec_env, subproc)
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
    paths = [_monitor_path(monitor_dir, f"train_{i}") for i in range(n_envs)]
    if kind == "native":
        from agents.vec_env import NativeVecEnv

        venv = NativeVecEnv(
            n_envs,
            env_kwargs=env_kwargs,
            n_threads=n_threads,
            monitor_paths=paths,
            info_keywords=info_keywords,
            monitor_append=monitor_append,
        )
    else:
        fns = [_EnvFactory(env_kwargs, info_keywords, p, append=monitor_append) for p in paths]
        venv = SubprocVecEnv(fns) if kind == "subproc" and n_envs > 1 else DummyVecEnv(fns)
    venv.seed(int(seed))
    return venv


def make_eval_vec_env(
    scenarios: Sequence[int],
    *,
    split: str = "validation",
    env_kwargs: Mapping[str, Any] | None = None,
    monitor_dir=None,
    info_keywords: Sequence[str] = INFO_KEYWORDS,
    n_envs: int = 1,
    subproc: bool | None = None,
    vec_env: str | None = None,
    n_threads: int | None = None,
    monitor_append: bool = False,
):
    """Vec env for the EvalCallback: ``n_envs`` envs, env ``i`` cycling its own share of ``scenarios``.

    SB3's ``evaluate_policy`` runs ``n_eval_episodes // n_envs`` episodes in each env; with
    ``n_eval_episodes = len(scenarios)`` and shares of equal length, every evaluation covers every
    scenario exactly once. ``len(scenarios)`` must therefore be a multiple of ``n_envs``. ``vec_env`` as
    in :func:`make_vec_env` (the native kind cycles the same shares in the same order as the
    ``FixedScenarioCycle`` workers; Monitor CSVs ``<monitor_dir>/eval_<i>.monitor.csv``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kind = _vec_env_kind(vec_env, subproc)
    scen = [int(k) for k in scenarios]
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
    if not scen or len(scen) % n_envs:
        raise ValueError(
            f"the number of evaluation scenarios ({len(scen)}) must be a positive multiple of "
            f"n_envs ({n_envs})"
        )
    if split == "test":
        raise ValueError(
            "split: the test scenarios are for the benchmark only, not for training-time evaluation"
        )
    share = len(scen) // n_envs
    shares = [scen[i * share : (i + 1) * share] for i in range(n_envs)]
    paths = [_monitor_path(monitor_dir, f"eval_{i}") for i in range(n_envs)]
    if kind == "native":
        from agents.vec_env import NativeVecEnv

        return NativeVecEnv(
            n_envs,
            env_kwargs=env_kwargs,
            n_threads=n_threads,
            monitor_paths=paths,
            info_keywords=info_keywords,
            scenarios=shares,
            split=split,
            monitor_append=monitor_append,
        )
    fns = [
        _EnvFactory(env_kwargs, info_keywords, p, scenarios=sh, split=split, append=monitor_append)
        for p, sh in zip(paths, shares, strict=True)
    ]
    return SubprocVecEnv(fns) if kind == "subproc" and n_envs > 1 else DummyVecEnv(fns)


def set_leave_prior(model, p_leave: float, *, leave_action: int | None = None) -> None:
    """Start the policy near do-nothing: initial P(leave) = ``p_leave`` per band, the rest shared equally.

    Sets the bias of the policy's action layer (``MultiDiscrete``: ``k`` logits per band, leave plus the
    env's ``k - 1`` methods, in band order) to ``[log(p_leave / q), 0, ..., 0]`` with
    ``q = (1 - p_leave) / (k - 1)`` (``k = 3``, ``q = (1 - p_leave) / 2`` for the default two methods; the
    layer's weights are initialised ~0.01, so the initial logits are the biases). Why: the mobilisation
    cost is charged once per method used, so with a uniform start (every band treated with probability
    2/3) the marginal cost of treating one more band is almost zero and the factorised policy gets little
    signal; starting near do-nothing makes each treatment's cost and benefit visible, while every band
    still explores (1 - p_leave of the time).

    A ``Discrete(k)`` policy (``train.py --action-set``: ``k`` rows of the env's actions) starts with
    P(``leave_action``) = ``p_leave``, the index of its do-nothing action, and the other ``k - 1`` actions
    sharing the rest equally (bias ``log(p_leave / q)`` at ``leave_action``, 0 elsewhere, ``q = (1 -
    p_leave) / (k - 1)``); ``leave_action`` is needed there and only there.
    """
    import torch
    from gymnasium import spaces

    if not 0.0 < float(p_leave) < 1.0:
        raise ValueError(f"p_leave must be in (0, 1), got {p_leave}")
    net = model.policy.action_net
    if isinstance(model.action_space, spaces.Discrete):
        n = int(model.action_space.n)
        if n < 2 or net.bias.shape[0] != n:
            raise ValueError(
                f"set_leave_prior needs a Discrete(k) action space with k >= 2, got Discrete({n})"
            )
        if isinstance(leave_action, bool) or not isinstance(leave_action, (int, np.integer)):
            raise ValueError(
                f"leave_action: a Discrete({n}) policy needs the index of its do-nothing action "
                f"(0..{n - 1}), got {leave_action!r}"
            )
        if not 0 <= int(leave_action) < n:
            raise ValueError(f"leave_action must be in 0..{n - 1}, got {leave_action}")
        bias = np.zeros(n, dtype=np.float32)
        bias[int(leave_action)] = math.log(float(p_leave) / ((1.0 - float(p_leave)) / (n - 1)))
        with torch.no_grad():
            net.bias.copy_(torch.as_tensor(bias))
        return
    if leave_action is not None:
        raise ValueError(
            "leave_action is for a Discrete action space only (the MultiDiscrete prior is per band)"
        )
    nvec = np.asarray(model.action_space.nvec)
    k = int(nvec.flat[0]) if nvec.size else 0
    if net.bias.shape[0] != int(nvec.sum()) or k < 2 or np.any(nvec != k):
        raise ValueError(
            f"set_leave_prior needs a MultiDiscrete([k] * n) action space (k >= 2), got nvec {nvec.tolist()}"
        )
    q = (1.0 - float(p_leave)) / (k - 1)
    bias = np.zeros(int(nvec.sum()), dtype=np.float32)
    bias[0::k] = math.log(float(p_leave) / q)
    with torch.no_grad():
        net.bias.copy_(torch.as_tensor(bias))


# --------------------------------------------------------------------------------------------------
# Callbacks
# --------------------------------------------------------------------------------------------------
def _base_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class InfoTermsCallback(_base_callback()):
    """Log the reward terms and outcomes of finished episodes to TensorBoard (``episode/<key>`` means).

    Reads the ``info`` of every env at the steps where an episode ends (``dones``), so it works with or
    without Monitor ``info_keywords``.
    """

    def __init__(self, keys: Sequence[str] = INFO_KEYWORDS, verbose: int = 0):
        super().__init__(verbose)
        self.keys = tuple(keys)

    def _on_step(self) -> bool:
        infos = self.locals.get("infos", [])
        dones = self.locals.get("dones", np.zeros(len(infos), dtype=bool))
        for info, done in zip(infos, dones, strict=False):
            if not done:
                continue
            for k in self.keys:
                if k in info:
                    v = float(info[k])
                    if math.isfinite(v):
                        self.logger.record_mean(f"episode/{k}", v)
        return True


class TqdmCallback(_base_callback()):
    """A tqdm progress bar over the timesteps of ``learn`` (counts from the resumed step)."""

    def __init__(self, total_timesteps: int):
        super().__init__(0)
        self.total = int(total_timesteps)
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=self.total,
            initial=min(self.num_timesteps, self.total),
            desc="PPO",
            unit="step",
            dynamic_ncols=True,
        )

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.n = min(self.num_timesteps, self.total)
            self.bar.refresh()
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.n = min(self.num_timesteps, self.total)
            self.bar.refresh()
            self.bar.close()
            self.bar = None
