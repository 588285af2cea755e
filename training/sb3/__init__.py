"""Stable-Baselines3 on barswarm: parameter-sharing VecEnv, PPO/SAC, behaviour cloning, DAgger, the set policy.

The command is ``python -m training.train`` (``barswarm-train``, ``train``); a saved run loads
with ``training.sb3.policy.load_policy`` (or ``training.load_policy``). Imports only ``training.core``.
"""
