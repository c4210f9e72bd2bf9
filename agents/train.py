"""Train PPO (stable-baselines3) on ``tbi_env/TrackMaintenance-v0`` (``train.py`` and ``tbi train``).

``python train.py`` (or ``tbi train``) uses the defaults of ``agents/hyperparams/ppo.yml`` (rl-zoo3
format, installed with the package) and finishes in about 10 minutes on a 2-core machine. It shows a
progress bar, logs to TensorBoard (``<out>/tb``; reward terms under ``episode/``), evaluates on the
fixed validation scenarios during training (``EvalCallback`` on an env that cycles them; best model in
``<out>/best_model.zip``), writes checkpoints (``<out>/checkpoints/``), and saves
``<out>/final_model.zip`` with ``<out>/config.yml`` (everything it was trained with).
``--resume <checkpoint.zip>`` continues a run up to ``--total-steps`` in total. ``--ray [ADDRESS]``
collects the experience on a Ray cluster (:class:`agents.ray_vec_env.RayVecEnv`: the sub-envs in
``--ray-workers`` actors, the learner here; the same model as the local run for the same seed and
``--n-envs``; needs ``pip install 'tbi-env[ray]'``). ``--action-set FILE`` lets PPO act in ``Discrete(k)``
over ``k`` of the env's actions (:mod:`agents.action_set`, e.g. the reduced action set of a fitted report;
saved as ``action_set.json`` next to the models, where :class:`agents.evaluation.SB3Policy` reads it).

Nothing is ever clobbered: every argument, the hyperparameter file, the env arguments, the checkpoint to
resume and the output folder are checked before anything is written; a non-empty ``--out`` is refused
unless ``--resume`` continues the run in it (its Monitor CSVs and evaluation record are appended to) or
``--overwrite`` replaces it (only the files a training run writes are removed). Results are written
atomically (a temporary file in the same folder, then ``os.replace``).

Safe loading: the hyperparameter file is read with ``yaml.safe_load`` and its ``policy_kwargs`` /
``normalize`` strings with a parser of literals (:func:`agents.ppo.safe_literal`, nothing evaluated). The
normalisation statistics are written as JSON (``vecnormalize.json``; :mod:`agents.model_files`). **A model
zip (``--resume``) and an SB3 ``.pkl`` (``--vecnormalize``) hold pickles and execute code when loaded:
load only files you trust.**

Examples::

    python train.py                                   # defaults -> runs/ppo/final_model.zip
    python train.py --total-steps 6000 --seed 3 --out runs/ppo-s3
    python train.py --resume runs/ppo/checkpoints/ppo_1536_steps.zip --total-steps 6000
    python train.py --ray auto --n-envs 32 --ray-workers 8  # experience from the cluster of this machine
    python train.py --action-set agents/results/fitted/report.json --out runs/ppo-reduced
    tensorboard --logdir runs/ppo/tb
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.resources
import json
import math
import os
import platform
import re
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: the hyperparameter file installed with the package (``agents/hyperparams/ppo.yml``)
DEFAULT_HYPERPARAMS = Path(str(importlib.resources.files("agents").joinpath("hyperparams", "ppo.yml")))


#: what a training run writes into ``--out`` (``--overwrite`` removes these, nothing else)
RUN_ENTRIES = (
    "monitor",
    "checkpoints",
    "eval",
    "tb",
    "best_model.zip",
    "final_model.zip",
    "config.yml",
    "vecnormalize.json",
    "vecnormalize.pkl",
    "action_set.json",
)

MAX_TOTAL_STEPS = 10**9
MAX_THREADS = 1024
MAX_SEED = 2**32 - 1

SECURITY_NOTE = (
    "Model zips (--resume) and .pkl files (--vecnormalize) hold pickles and execute code when loaded: "
    "load only files you trust. This run writes its normalisation statistics as JSON (vecnormalize.json)."
)


def _json_object(text: str) -> dict:
    """argparse type of ``--env-kwargs``: a JSON object."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"not valid JSON ({exc.msg} at character {exc.pos}): {text!r}"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f'must be a JSON object such as \'{{"model": "small"}}\', got {text!r}'
        )
    return value


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default where there is one (not ``None`` / ``False``: those helps say what happens)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def build_parser(prog: str | None = "train.py") -> argparse.ArgumentParser:
    """The argument parser of ``train.py`` / ``tbi train`` (``prog``: the name shown in usage and errors)."""
    p = argparse.ArgumentParser(
        prog=prog,
        description="Train PPO on tbi_env/TrackMaintenance-v0 (stable-baselines3). Every input is checked "
        "before anything is written; a non-empty --out needs --resume or --overwrite.",
        epilog=SECURITY_NOTE,
        formatter_class=_HelpFormatter,
    )
    p.add_argument(
        "--total-steps",
        type=int,
        default=None,
        help="total environment steps (passages) to train for, counting a resumed model's steps "
        "(default: n_timesteps of the hyperparameter file)",
    )
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: n_envs of the file)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of PPO and of the training envs (worker i: seed + i)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/ppo"),
        help="output folder; must be empty or new unless --resume or --overwrite",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run in a non-empty --out (removes only what a training run writes there)",
    )
    p.add_argument(
        "--hyperparams",
        type=Path,
        default=DEFAULT_HYPERPARAMS,
        help="rl-zoo3 style YAML file (default: the one installed with the package)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        help="checkpoint .zip to continue training from (a pickle: load only files you trust); --out may "
        "be its run folder, whose Monitor CSVs and evaluations are then appended to",
    )
    p.add_argument(
        "--vecnormalize",
        type=Path,
        default=None,
        help="with --resume: the normalisation statistics to continue with, .json (safe) or a legacy SB3 "
        ".pkl (a pickle: executes code when loaded); default: the .json saved next to the checkpoint",
    )
    p.add_argument(
        "--env-kwargs",
        type=_json_object,
        default=None,
        help='JSON dict merged over the file\'s env_kwargs, e.g. \'{"model": "small"}\'',
    )
    p.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help="steps between evaluations on the validation scenarios (default: the steps to train / 5; "
        "0 = off)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=20,
        help="number of fixed validation scenarios (0 .. n-1), spread over n-envs eval processes",
    )
    p.add_argument(
        "--save-freq",
        type=int,
        default=None,
        help="steps between checkpoints (default: the steps to train / 5; 0 = off)",
    )
    p.add_argument(
        "--leave-prior",
        type=float,
        default=None,
        help="initial probability of 'leave' per band (policy starts near do-nothing; 0 = SB3's uniform "
        "start; default 0.8); not with --resume",
    )
    p.add_argument(
        "--vec-env",
        choices=("native", "subproc", "dummy"),
        default="native",
        help="native: the env's own vector env (one batched solve of all n-envs passages per "
        "step, in-process); subproc: SubprocVecEnv (one process per env); dummy: DummyVecEnv "
        "(in-process, one passage after the other). Same trajectories for the same seed",
    )
    p.add_argument(
        "--n-threads",
        type=int,
        default=None,
        help="threads of the batched solve with --vec-env native (default: all cores; results "
        "do not depend on it); with --ray also the threads (and CPUs reserved) of each Ray actor "
        "(default there: 1)",
    )
    p.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="collect the experience on a Ray cluster: the n-envs training envs in --ray-workers Ray actors "
        "(one batched solve per actor and step), the learner in this process; ADDRESS 'auto' (the cluster "
        "of this machine, 'ray start --head'), 'host:port' of its head node, 'ray://host:port', or none: "
        "a local Ray cluster. Same model as without --ray for the same seed and n-envs. The evaluation "
        "envs stay local (--vec-env). Needs pip install 'tbi-env[ray]'",
    )
    p.add_argument(
        "--ray-workers",
        type=int,
        default=None,
        help="with --ray: Ray actors holding the training envs (contiguous blocks of n-envs; default: "
        "min(n-envs, the cluster's CPUs / --n-threads)); results do not depend on it",
    )
    p.add_argument(
        "--action-set",
        type=Path,
        default=None,
        metavar="FILE",
        help="JSON table of k distinct env actions (one code per band: 0 leave, 1 grind, 2 tamp): PPO then "
        "acts in Discrete(k), action i being the table's row i, instead of in the env's MultiDiscrete "
        'space. {"actions": [[...], ...]} (k x n_bands integers) or a fitted report (report.json of '
        "python -m agents.fitted: its reduced_action_set). Saved as action_set.json next to the models "
        "(the benchmark reads it); --leave-prior is then the initial probability of the table's "
        "do-nothing action. With --resume the checkpoint's own set is used; a different one is refused",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    return p


# --------------------------------------------------------------------------------------------------
# The plan: every check, nothing written
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class TrainPlan:
    """A checked training run (:func:`plan_training`): everything :func:`train` needs, nothing written yet."""

    args: Any
    raw: dict
    zoo: dict
    ppo_kwargs: dict
    total: int
    n_envs: int
    env_kwargs: dict
    info_keywords: tuple
    norm: dict | None
    out: Path
    mode: str  # "new" | "resume" | "overwrite"
    eval_freq: int
    save_freq: int
    n_eval_envs: int
    leave_prior: float | None
    start_steps: int
    resume_model: Any  # the loaded checkpoint (PPO) or None
    stats: Any  # NormalizationStats to continue with, or None
    stats_path: Path | None
    previous_config: str | None
    previous_evaluations: dict | None
    action_set: Any = None  # agents.action_set.ActionSet (PPO acts in Discrete(k)) or None (MultiDiscrete)
    action_set_source: str | None = None  # the file it was read from


def _check_args(args) -> None:
    def ranged(name, v, lo, hi):
        if v is not None and not lo <= v <= hi:
            raise ValueError(f"--{name} must be in {lo}..{hi}, got {v}")

    from agents.ppo import MAX_ENVS
    from tbi_env.envs import scenarios as sc

    ranged("total-steps", args.total_steps, 1, MAX_TOTAL_STEPS)
    ranged("n-envs", args.n_envs, 1, MAX_ENVS)
    ranged("n-threads", args.n_threads, 1, MAX_THREADS)
    ranged("seed", args.seed, 0, MAX_SEED - MAX_ENVS)
    for name in ("eval_freq", "save_freq"):
        v = getattr(args, name)
        if v is not None and v < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0 (0 = off), got {v}")
    n_val = sc.n_scenarios("validation")
    if not 1 <= args.eval_episodes <= n_val:
        raise ValueError(
            f"--eval-episodes must be in 1..{n_val} (the size of the validation split), "
            f"got {args.eval_episodes}"
        )
    if args.leave_prior is not None:
        lp = args.leave_prior
        if not (math.isfinite(lp) and (lp == 0 or 0 < lp < 1)):
            raise ValueError(f"--leave-prior must be 0 (off) or in (0, 1), got {lp}")
        if args.resume is not None:
            raise ValueError("--leave-prior sets the initial policy; it cannot be used with --resume")
    ranged("ray-workers", getattr(args, "ray_workers", None), 1, MAX_ENVS)
    ray_address = getattr(args, "ray", None)
    if args.n_threads is not None and args.vec_env != "native" and ray_address is None:
        raise ValueError(f"--n-threads is for --vec-env native only, got --vec-env {args.vec_env}")
    if getattr(args, "ray_workers", None) is not None and ray_address is None:
        raise ValueError("--ray-workers is for --ray only (the Ray actors holding the training envs)")
    if ray_address is not None:
        if not isinstance(ray_address, str) or not ray_address.strip():
            raise ValueError(
                f"--ray: {ray_address!r} is not an address; give 'auto', 'host:port', 'ray://host:port' "
                "or no ADDRESS (a local cluster)"
            )
        import importlib.util

        from agents.ray_vec_env import RAY_INSTALL_HINT

        if importlib.util.find_spec("ray") is None:
            raise ValueError(f"--ray needs Ray, which is not installed: {RAY_INSTALL_HINT}")
    if args.resume is not None and args.overwrite:
        raise ValueError("--resume continues the run in --out, --overwrite replaces it: give one of them")
    if args.vecnormalize is not None and args.resume is None:
        raise ValueError("--vecnormalize is for --resume only (a new run starts fresh statistics)")
    if args.env_kwargs is not None and not isinstance(args.env_kwargs, dict):
        raise ValueError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")


def _check_out_writable(out: Path) -> None:
    """``--out`` is a folder (or will be one) in a folder this process may write."""
    import os

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {str(out)!r} exists and is not a folder")
    anc = out
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise ValueError(f"--out: {str(anc)!r} is a file, so {str(out)!r} cannot be created")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"--out: no permission to write in {str(anc)!r}")


def _checkpoint_steps(folder: Path) -> list[int]:
    if not folder.is_dir():
        return []
    out = []
    for f in folder.iterdir():
        m = re.fullmatch(r"ppo_(\d+)_steps\.zip", f.name)
        if m:
            out.append(int(m.group(1)))
    return sorted(out)


def _previous_evaluations(out: Path, n_episodes: int) -> dict | None:
    """The evaluation record of the run in ``out`` (``eval/evaluations.npz``, read without pickles)."""
    import numpy as np

    f = out / "eval" / "evaluations.npz"
    if not f.is_file():
        return None
    try:
        with np.load(f, allow_pickle=False) as z:
            d = {k: np.asarray(z[k]) for k in ("timesteps", "results", "ep_lengths")}
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"--resume: {str(f)!r} is not a readable evaluation record ({exc})") from None
    if d["results"].ndim != 2 or d["results"].shape[1] != n_episodes:
        raise ValueError(
            f"--eval-episodes {n_episodes} differs from the {d['results'].shape[-1]} episodes per evaluation "
            f"of the run in {str(out)!r} ({f.name}); resume with the same --eval-episodes or another --out"
        )
    return d


def plan_training(args) -> TrainPlan:
    """Check everything a run needs — arguments, hyperparameters, env arguments, the checkpoint and the
    statistics to resume from, the output folder — without writing anything; return the :class:`TrainPlan`.

    Raises ``ValueError`` / ``TypeError`` naming the option or key, the value and what is valid.
    """
    from agents import model_files as F
    from agents import ppo as H
    from agents.action_set import load_action_set
    from agents.evaluation import make_eval_env

    _check_args(args)
    raw, hp = H.load_hyperparams(args.hyperparams)
    zoo, ppo_kwargs = hp["zoo"], dict(hp["ppo"])
    n_envs = int(args.n_envs or zoo.get("n_envs", 2))
    n_steps = int(ppo_kwargs.get("n_steps", 2048))
    if n_steps * n_envs < 2:
        raise ValueError(f"n_steps {n_steps} x n_envs {n_envs} must be >= 2 (SB3 needs a rollout of 2 steps)")
    batch = ppo_kwargs.get("batch_size", 64)
    if batch > n_steps * n_envs:
        raise ValueError(
            f"hyperparameters: batch_size {batch} is larger than a rollout "
            f"(n_steps {n_steps} x n_envs {n_envs})"
        )
    ray_workers = getattr(args, "ray_workers", None)
    if ray_workers is not None and ray_workers > n_envs:
        raise ValueError(
            f"--ray-workers {ray_workers} is more than the {n_envs} training envs (n-envs): every actor "
            "holds at least one env"
        )
    total = int(args.total_steps or zoo.get("n_timesteps", 3000))
    env_kwargs = {**dict(zoo.get("env_kwargs") or {}), **dict(args.env_kwargs or {})}
    info_keywords = tuple((zoo.get("monitor_kwargs") or {}).get("info_keywords", H.INFO_KEYWORDS))
    norm = zoo.get("normalize")
    try:
        env = make_eval_env(env_kwargs)
    except (ValueError, TypeError, KeyError, OSError) as exc:  # any refusal of the env's arguments
        kind = TypeError if isinstance(exc, TypeError) else ValueError
        raise kind(f"env_kwargs {env_kwargs}: {exc}") from None
    try:
        obs_shape = tuple(env.observation_space.shape)
        nvec = [int(x) for x in env.action_space.nvec]
    finally:
        env.close()
    aset_file = getattr(args, "action_set", None)
    aset = None if aset_file is None else load_action_set(aset_file, nvec, name="--action-set")
    aset_source = None if aset_file is None else str(aset_file)
    out = Path(args.out)
    _check_out_writable(out)
    non_empty = out.is_dir() and any(out.iterdir())
    mode = "resume" if args.resume is not None else ("overwrite" if args.overwrite and non_empty else "new")
    if non_empty and mode == "new":
        raise ValueError(
            f"--out: {str(out)!r} is not empty (a previous run?); continue it with --resume CHECKPOINT, "
            "replace it with --overwrite, or choose another --out"
        )
    start = 0
    model = stats = stats_path = None
    prev_config = prev_eval = None
    if args.resume is not None:
        info = F.check_model_zip(args.resume, name="--resume")
        if info["obs_shape"] is not None and tuple(info["obs_shape"]) != obs_shape:
            raise ValueError(
                f"--resume: the checkpoint's observations have shape {tuple(info['obs_shape'])}, the env's "
                f"{obs_shape} (other env_kwargs?)"
            )
        if info["nvec"] is not None and info["nvec"] != nvec:
            raise ValueError(
                f"--resume: the checkpoint's actions are MultiDiscrete({info['nvec']}), the env's "
                f"MultiDiscrete({nvec}) (other env_kwargs?)"
            )
        aset, aset_source = _resume_action_set(args.resume, info, aset, aset_source, nvec)
        if info["n_envs"] != n_envs:
            raise ValueError(f"--n-envs {n_envs} differs from the checkpoint's {info['n_envs']}")
        start = info["num_timesteps"]
        if start >= total:
            raise ValueError(
                f"--total-steps {total} is not above the checkpoint's {start} steps: nothing to train "
                "(--total-steps counts the resumed model's steps)"
            )
        if args.vecnormalize is not None:
            if not norm:
                raise ValueError("--vecnormalize: the hyperparameters do not normalise (normalize: false)")
            stats_path = Path(args.vecnormalize)
            if stats_path.suffix == ".pkl":
                stats = F.load_pickled_vecnormalize(stats_path)
            else:
                stats = F.load_stats(stats_path)
        elif norm:
            stats_path = F.stats_next_to(args.resume)
            if stats_path is not None:
                stats = F.load_stats(stats_path)
            elif (pkl := F.pickle_next_to(args.resume)) is not None:
                raise ValueError(
                    f"--resume: the checkpoint's normalisation statistics are a pickle, {str(pkl)!r}; "
                    f"{F.PICKLE_WARNING}. Name it to use it: --vecnormalize {pkl}"
                )
        if stats is not None:
            if stats.obs_shape is not None and stats.obs_shape != obs_shape:
                raise ValueError(
                    f"--vecnormalize: {str(stats_path)!r} holds statistics of observations of shape "
                    f"{stats.obs_shape}, the env's are {obs_shape}"
                )
            for key in ("norm_obs", "norm_reward"):
                if getattr(stats, key) != bool(norm.get(key, True)):
                    raise ValueError(
                        f"--vecnormalize: {str(stats_path)!r} has {key}={getattr(stats, key)}, the "
                        f"hyperparameters' normalize has {key}={bool(norm.get(key, True))}"
                    )
        if non_empty:
            if not Path(args.resume).resolve().is_relative_to(out.resolve()):
                raise ValueError(
                    f"--out: {str(out)!r} is not empty and {str(args.resume)!r} is not one of its "
                    "checkpoints; --resume continues the run in --out, so resume one of its own "
                    "checkpoints or choose an empty --out"
                )
            columns = ",".join(["r", "l", "t", *info_keywords])
            for f in sorted((out / "monitor").glob("*.monitor.csv")):
                lines = f.read_text(encoding="utf-8", errors="replace").splitlines()[:2]
                if len(lines) < 2 or lines[1] != columns:
                    raise ValueError(
                        f"--resume: {str(f)!r} has the columns {lines[1] if len(lines) > 1 else '(none)'!r}, "
                        f"this run would append {columns!r}; resume with the same monitor_kwargs or "
                        "choose another --out"
                    )
            later = [n for n in _checkpoint_steps(out / "checkpoints") if n > start]
            if later:
                raise ValueError(
                    f"--resume: {str(out / 'checkpoints')!r} holds checkpoints after step {start} "
                    f"({', '.join(f'ppo_{n}_steps.zip' for n in later[:3])}); resuming from an earlier "
                    "checkpoint into this folder would replace them: choose another --out"
                )
            if (out / "config.yml").is_file():
                prev_config = (out / "config.yml").read_text(encoding="utf-8", errors="replace")
    # defaults: five evaluations / checkpoints over the steps still to train (total / 5 for a new run)
    eval_freq = (total - start) // 5 if args.eval_freq is None else args.eval_freq
    save_freq = (total - start) // 5 if args.save_freq is None else args.save_freq
    for name, v in (("eval-freq", args.eval_freq), ("save-freq", args.save_freq)):
        if v is not None and v > total - start:
            raise ValueError(
                f"--{name} {v} is more than the {total - start} steps to train: it would never fire "
                "(0 turns it off)"
            )
    if args.resume is not None and non_empty and eval_freq > 0:
        prev_eval = _previous_evaluations(out, args.eval_episodes)
    if args.resume is not None:
        from stable_baselines3 import PPO

        try:
            model = PPO.load(
                str(args.resume),
                device="cpu",
                tensorboard_log=str(out / "tb"),
                verbose=args.verbose,
            )
        except Exception as exc:  # a damaged model zip can fail in many ways
            raise ValueError(
                f"--resume: cannot load {str(args.resume)!r}: {type(exc).__name__}: {exc}"
            ) from None
    if getattr(args, "ray", None) is not None:  # connect now: an unreachable cluster is refused unwritten
        from agents.ray_vec_env import connect_ray

        want = None if ray_workers is None else ray_workers * int(args.n_threads or 1)
        # a local cluster: this machine's cores, or enough CPUs for the actors asked for
        connect_ray(args.ray, num_cpus=None if want is None else max(want, os.cpu_count() or 1))
    n_eval_envs = n_envs if args.eval_episodes % n_envs == 0 else 1
    leave_prior = None if args.resume is not None else (0.8 if args.leave_prior is None else args.leave_prior)
    if aset is not None and leave_prior and (aset.leave_index is None or aset.k < 2):
        if args.leave_prior is not None:
            raise ValueError(
                f"--leave-prior {args.leave_prior} with --action-set sets the initial probability of the "
                f"do-nothing action {[0] * aset.n_bands}, which the {aset.k} action(s) of {aset_source!r} "
                "lack (or it is the only one); add it to the set or give --leave-prior 0"
            )
        leave_prior = 0.0  # the default prior needs a do-nothing action among others: a uniform start
    return TrainPlan(
        args=args,
        raw=raw,
        zoo=zoo,
        ppo_kwargs=ppo_kwargs,
        total=total,
        n_envs=n_envs,
        env_kwargs=env_kwargs,
        info_keywords=info_keywords,
        norm=norm,
        out=out,
        mode=mode,
        eval_freq=eval_freq,
        save_freq=save_freq,
        n_eval_envs=n_eval_envs,
        leave_prior=leave_prior,
        start_steps=start,
        resume_model=model,
        stats=stats,
        stats_path=stats_path,
        previous_config=prev_config,
        previous_evaluations=prev_eval,
        action_set=aset,
        action_set_source=aset_source,
    )


def _resume_action_set(resume: Path, info: dict, aset, aset_source: str | None, nvec: list[int]):
    """The action set a resumed run continues with: the checkpoint's own (``action_set.json`` next to it),
    which ``--action-set`` may repeat but not change; none for a ``MultiDiscrete`` checkpoint."""
    from agents.action_set import ACTION_SET_FILE, action_set_next_to, load_action_set

    n = info.get("n_actions")
    if n is None:
        if aset is not None:
            raise ValueError(
                f"--action-set: the checkpoint {str(resume)!r} acts in MultiDiscrete({info['nvec']}) "
                "(trained without --action-set); a resumed run keeps its action space: leave out "
                "--action-set"
            )
        return None, None
    saved_path = action_set_next_to(resume)
    if saved_path is None:
        raise ValueError(
            f"--resume: the checkpoint {str(resume)!r} acts in Discrete({n}) (trained with --action-set) "
            f"but has no {ACTION_SET_FILE} next to it: copy its run's {ACTION_SET_FILE} into "
            f"{str(resume.parent)!r}"
        )
    saved = load_action_set(saved_path, nvec, name="--resume: action set")
    if saved.k != n:
        raise ValueError(
            f"--resume: {str(saved_path)!r} holds {saved.k} actions, the checkpoint acts in Discrete({n})"
        )
    if aset is not None and not aset.same_as(saved):
        raise ValueError(
            f"--action-set {aset_source!r} differs from the action set the checkpoint was trained with "
            f"({str(saved_path)!r}); a resumed run keeps its actions: leave out --action-set or give "
            "that file"
        )
    return saved, str(saved_path) if aset_source is None else aset_source


# --------------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------------
def _versions() -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    import tbi_env

    return {
        "tbi_env": tbi_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def _yaml_safe(obj):
    if isinstance(obj, dict):
        return {str(k): _yaml_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_yaml_safe(v) for v in obj]
    if isinstance(obj, bool) or obj is None:
        return obj
    for t in (int, float, str):  # plain types (also for subclasses such as torch's version string)
        if isinstance(obj, t):
            return t(obj)
    return str(obj)


def _vecnormalize_next_to(model_path: Path) -> Path | None:
    """The JSON normalisation statistics saved with a model (:func:`agents.model_files.stats_next_to`)."""
    from agents.model_files import stats_next_to

    return stats_next_to(model_path)


def _callbacks():
    """Callback classes that write atomically (built lazily: SB3 is imported only when training)."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    from agents.model_files import NormalizationStats, atomic_path

    class AtomicCheckpoint(CheckpointCallback):
        """SB3's ``CheckpointCallback``, writing each file atomically, statistics as JSON."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                with atomic_path(self._checkpoint_path(extension="zip")) as tmp:
                    self.model.save(str(tmp))
                vn = self.model.get_vec_normalize_env()
                if self.save_vecnormalize and vn is not None:
                    NormalizationStats.from_vecnormalize(vn).save(
                        self._checkpoint_path("vecnormalize_", "json")
                    )
            return True

    class SaveBest(BaseCallback):
        """``callback_on_new_best`` of the EvalCallback: ``best_model.zip``, written atomically."""

        def __init__(self, path: Path):
            super().__init__(0)
            self.path = Path(path)

        def _on_step(self) -> bool:
            with atomic_path(self.path) as tmp:
                self.model.save(str(tmp))
            return True

    class AtomicEval(EvalCallback):
        """SB3's ``EvalCallback`` whose ``evaluations.npz`` is replaced atomically and, when a run is
        resumed in its folder, continues the folder's record (and its best mean reward)."""

        def __init__(self, *args, log_dir: Path, previous: dict | None = None, **kwargs):
            super().__init__(*args, log_path=str(log_dir), **kwargs)
            self.final_npz = Path(log_dir) / "evaluations.npz"
            self.log_path = str(Path(log_dir) / ".evaluations.tmp")  # np.savez adds .npz
            if previous is not None:
                self.evaluations_timesteps = [int(t) for t in previous["timesteps"]]
                self.evaluations_results = [list(r) for r in previous["results"]]
                self.evaluations_length = [list(n) for n in previous["ep_lengths"]]
                if len(previous["results"]):
                    self.best_mean_reward = float(max(r.mean() for r in previous["results"]))

        def _on_step(self) -> bool:
            cont = super()._on_step()
            tmp = Path(self.log_path + ".npz")
            if tmp.is_file():
                tmp.replace(self.final_npz)
            return cont

    return AtomicCheckpoint, SaveBest, AtomicEval


def _prepare_out(plan: TrainPlan) -> None:
    """Create ``--out``; with ``--overwrite`` remove what a previous run wrote there (nothing else)."""
    if plan.mode == "overwrite":
        for name in RUN_ENTRIES:
            p = plan.out / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            elif p.exists() or p.is_symlink():
                p.unlink()
    plan.out.mkdir(parents=True, exist_ok=True)


def _ray_vec_env(plan: TrainPlan, append: bool):
    """The training vec env of ``--ray``: :class:`agents.ray_vec_env.RayVecEnv`, seeded as
    :func:`agents.ppo.make_vec_env` seeds the local one (env ``i``: ``seed + i``), the same Monitor CSVs."""
    from agents.ray_vec_env import RayVecEnv

    args, n_envs = plan.args, plan.n_envs
    threads = int(args.n_threads or 1)
    workers = args.ray_workers
    (plan.out / "monitor").mkdir(parents=True, exist_ok=True)
    venv = RayVecEnv(
        n_envs,
        n_workers=workers,
        address=args.ray,
        env_kwargs=plan.env_kwargs,
        n_threads=threads,
        monitor_paths=[str(plan.out / "monitor" / f"train_{i}") for i in range(n_envs)],
        info_keywords=plan.info_keywords,
        monitor_append=append,
    )
    venv.seed(int(args.seed))
    return venv


def train(args) -> Path:
    """Run the training described by parsed ``args``; return the path of the final model.

    Everything is checked first (:func:`plan_training`); only then is ``--out`` created or changed.
    """
    plan = plan_training(args)
    return run_plan(plan)


def run_plan(plan: TrainPlan) -> Path:
    """Train as :func:`plan_training` planned (the checks are done; this writes into ``plan.out``)."""
    import torch
    import yaml
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from agents import ppo as H
    from agents.evaluation import ENV_ID
    from agents.model_files import NormalizationStats, atomic_path, atomic_write_text

    args, out, norm, n_envs, total = plan.args, plan.out, plan.norm, plan.n_envs, plan.total
    zoo, ppo_kwargs, env_kwargs, info_keywords = (
        plan.zoo,
        plan.ppo_kwargs,
        plan.env_kwargs,
        plan.info_keywords,
    )
    AtomicCheckpoint, SaveBest, AtomicEval = _callbacks()
    torch.set_num_threads(1)
    _prepare_out(plan)
    aset = plan.action_set
    if aset is not None:  # the table next to every model this run writes (SB3Policy reads it)
        from agents.action_set import ACTION_SET_FILE

        aset.save(out / ACTION_SET_FILE)
        if plan.save_freq > 0:
            aset.save(out / "checkpoints" / ACTION_SET_FILE)
    append = plan.mode == "resume"
    started = _dt.datetime.now(_dt.UTC)
    t0 = time.perf_counter()

    ray_address = getattr(args, "ray", None)
    if ray_address is not None:
        venv = _ray_vec_env(plan, append)
    else:
        venv = H.make_vec_env(
            n_envs,
            seed=args.seed,
            env_kwargs=env_kwargs,
            monitor_dir=out / "monitor",
            info_keywords=info_keywords,
            vec_env=args.vec_env,
            n_threads=args.n_threads,
            monitor_append=append,
        )
    ray_info = None if ray_address is None else {"address": ray_address, "workers": int(venv.n_workers)}
    eval_env = None
    try:
        if aset is not None:  # PPO acts in Discrete(k): index i -> the env's action aset.actions[i]
            from agents.vec_env import VecActionTable

            venv = VecActionTable(venv, aset)
        if plan.eval_freq > 0:
            eval_env = H.make_eval_vec_env(
                range(args.eval_episodes),
                env_kwargs=env_kwargs,
                n_envs=plan.n_eval_envs,
                monitor_dir=out / "monitor",
                info_keywords=info_keywords,
                vec_env=args.vec_env,
                n_threads=args.n_threads,
                monitor_append=append,
            )
            if aset is not None:  # the learning curves: the same mapping of the actions
                eval_env = VecActionTable(eval_env, aset)
        if norm:
            venv = VecNormalize(venv, gamma=ppo_kwargs.get("gamma", 0.99), **norm)
            if plan.stats is not None:
                plan.stats.apply_to(venv)
            if eval_env is not None:
                eval_env = VecNormalize(
                    eval_env, training=False, norm_reward=False, norm_obs=norm.get("norm_obs", True)
                )
        if plan.resume_model is not None:
            model = plan.resume_model
            model.set_env(venv, force_reset=True)
        else:
            model = PPO(
                zoo.get("policy", "MlpPolicy"),
                venv,
                seed=args.seed,
                device="cpu",
                tensorboard_log=str(out / "tb"),
                policy_kwargs=zoo.get("policy_kwargs"),
                verbose=args.verbose,
                **ppo_kwargs,
            )
            if plan.leave_prior:  # Discrete(k): the prior sits on the table's do-nothing action
                H.set_leave_prior(
                    model, plan.leave_prior, leave_action=None if aset is None else aset.leave_index
                )
        remaining = total - int(model.num_timesteps)
        callbacks = [H.InfoTermsCallback(info_keywords)]
        if plan.save_freq > 0:
            callbacks.append(
                AtomicCheckpoint(
                    save_freq=max(plan.save_freq // n_envs, 1),
                    save_path=str(out / "checkpoints"),
                    name_prefix="ppo",
                    save_vecnormalize=bool(norm),
                )
            )
        if eval_env is not None:
            callbacks.append(
                AtomicEval(
                    eval_env,
                    n_eval_episodes=args.eval_episodes,
                    eval_freq=max(plan.eval_freq // n_envs, 1),
                    best_model_save_path=None,
                    callback_on_new_best=SaveBest(out / "best_model.zip"),
                    log_dir=out / "eval",
                    previous=plan.previous_evaluations,
                    deterministic=True,
                    verbose=args.verbose,
                )
            )
        if not args.no_progress:
            callbacks.append(H.TqdmCallback(total))
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(callbacks),
                tb_log_name="PPO",
                reset_num_timesteps=args.resume is None,
                progress_bar=False,
            )
        final = out / "final_model.zip"
        with atomic_path(final) as tmp:
            model.save(str(tmp))
        if norm:
            NormalizationStats.from_vecnormalize(venv).save(out / "vecnormalize.json")
        wall = time.perf_counter() - t0
        config = {
            "env_id": ENV_ID,
            "env_kwargs": env_kwargs,
            "algo": "PPO",
            "hyperparams_file": str(args.hyperparams),
            "hyperparams": plan.raw,
            "total_steps": total,
            "num_timesteps": int(model.num_timesteps),
            "n_envs": n_envs,
            "seed": args.seed,
            "leave_prior": plan.leave_prior,
            "vec_env": args.vec_env,
            "n_threads": args.n_threads,
            "ray": ray_info,
            "eval": {
                "split": "validation",
                "scenarios": list(range(args.eval_episodes)),
                "freq_steps": plan.eval_freq,
            },
            "save_freq_steps": plan.save_freq,
            "resumed_from": None if args.resume is None else str(args.resume),
            "normalization_stats": "vecnormalize.json" if norm else None,
            "resumed_with_stats": None if plan.stats_path is None else str(plan.stats_path),
            "out_mode": plan.mode,
            "started_utc": started.isoformat(timespec="seconds"),
            "wall_time_s": round(wall, 1),
            "machine": {
                "platform": platform.platform(),
                "processor": platform.processor(),
                "cpu_count": os.cpu_count(),
            },
            "versions": _versions(),
        }
        if aset is not None:  # only then: the config of a MultiDiscrete run is unchanged
            config["action_set"] = {
                "source": plan.action_set_source,
                "file": ACTION_SET_FILE,
                "k": aset.k,
                "leave_index": aset.leave_index,
            }
        if plan.previous_config is not None:
            try:
                config["previous_config"] = yaml.safe_load(plan.previous_config)
            except yaml.YAMLError:
                config["previous_config"] = plan.previous_config
        atomic_write_text(out / "config.yml", yaml.safe_dump(_yaml_safe(config), sort_keys=False))
        print(
            f"saved {final} ({int(model.num_timesteps)} steps, {wall:.0f} s); config in {out / 'config.yml'}"
        )
        return final
    finally:
        venv.close()
        if eval_env is not None:
            eval_env.close()


def main(argv: list[str] | None = None, *, prog: str | None = "train.py") -> int:
    """Run ``train.py`` / ``tbi train`` with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    0 on success; 2 for a bad argument (argparse's own errors exit 2 as well), printed as one
    ``<prog>: error: ...`` line; nothing is written for a bad argument.
    """
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    from tbi_env._threads import single_threaded

    single_threaded()  # one thread per process: this one, its env workers and torch
    try:
        train(args)
    except (ValueError, TypeError, OSError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0
