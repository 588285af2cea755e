"""Ray RLlib on barswarm: one PPO policy shared by every bar, scaled out over env runners.

The command is ``python -m training.rllib_train`` (``barswarm-rllib``, ``train``); a checkpoint loads
with ``training.rllib.policy.load_rllib_policy`` (or ``training.load_policy``). Imports only ``training.core``.
"""
