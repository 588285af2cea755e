"""Tests of barswarm_env.embodiments.unicycle."""
