"""Physics of tbi-env: irregularity, vehicles, rail, rail bed, bridge, contact, time integration.

Nothing in this subpackage imports gymnasium, stable-baselines3 or torch; the environment in
:mod:`tbi_env.envs` only orchestrates it. All quantities are SI.
"""
