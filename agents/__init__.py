"""Maintenance policies and the benchmark for ``tbi_env/TrackMaintenance-v0``.

- :mod:`agents.baselines` — do-nothing, treat-everything, random, condition-based threshold.
- :mod:`agents.grid_search` — the best threshold policy by a grid search on the train split.
- :mod:`agents.oracle` — exhaustive search over all actions with the true irregularity.
- :mod:`agents.full_feedback` — the reward of every action of many scenarios (the oracle's search).
- :mod:`agents.fitted` — observation-only baselines fitted on such a dataset (no solves).
- :mod:`agents.evaluation` — the one evaluation path (fixed scenarios, common random numbers).
- :mod:`agents.stats` — bootstrap CIs, interquartile mean.
- :mod:`agents.benchmark` — ``python -m agents.benchmark``: the benchmark table, CSV and plot.
- :mod:`agents.reference` — the committed reference results of the baselines and the oracle.
- :mod:`agents.registry` — what the benchmark and the reference set share (built-in policies, cache keys).
- :mod:`agents.train` — ``tbi train`` / ``train.py``: PPO training (hyperparameters in
  ``agents/hyperparams/ppo.yml``).
- :mod:`agents.ppo` — helpers for training PPO (hyperparameter checks, vec envs, callbacks).
- :mod:`agents.model_files` — model zips checked without loading them; normalisation statistics as JSON.

Importing :mod:`agents` is cheap; submodules load what they need.
"""

__all__ = [
    "baselines",
    "benchmark",
    "evaluation",
    "fitted",
    "full_feedback",
    "grid_search",
    "model_files",
    "oracle",
    "ppo",
    "reference",
    "registry",
    "stats",
    "train",
]
