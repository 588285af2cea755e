"""BenchMARL on barswarm, and the TorchRL env adapter it runs on (``torchrl_env``).

The command is ``python -m training.benchmarl_run`` (``barswarm-benchmarl``, ``run``; Hydra config in
``conf/``); an export loads with ``training.benchmarl.policy.load_benchmarl_policy`` (or
``training.load_policy``). Imports only ``training.core``.
"""
