"""Tests of barswarm_env.scenarios.orchard."""
