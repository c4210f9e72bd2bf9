# PPO hyperparameters for tbi-env, rl-zoo3 format (one entry per env id; see
# https://rl-baselines3-zoo.readthedocs.io). Read by `python train.py` (--hyperparams), and usable as is
# with `python -m rl_zoo3.train --algo ppo --env tbi_env/TrackMaintenance-v0 --gym-packages tbi_env
# --conf-file hyperparams/ppo.yml`.
#
# The default episode is a single passage (a contextual bandit: observe the track, choose grind/tamp per
# band, get the reward), so gamma and gae_lambda only matter with passages > 1. Budget: the defaults train in
# about 10 minutes on 2 CPU cores (n_envs = 2 SubprocVecEnv workers, one solver each).
tbi_env/TrackMaintenance-v0:
  n_envs: 2
  n_timesteps: !!float 3000
  policy: 'MlpPolicy'
  # rewards are O(-10) with a wide spread (wheel jumps): normalise them for the value loss (obs are already ~unit)
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  n_steps: 64            # per env: 128 passages per rollout
  batch_size: 32
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs: {}
  monitor_kwargs:
    info_keywords: [reward_cost, reward_comfort, reward_safety, maintenance_cost_eur, carbody_acceleration_max,
                    unloading_ratio_max, contact_lost]
