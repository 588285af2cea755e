"""What every trainer shares: arguments as dataclasses, run folders and their plan, env seeds, versions, layout checks.

Imports no trainer (``tests/training/test_training_layers.py``); ``training.sb3``, ``training.rllib`` and
``training.benchmarl`` each import only this.
"""
