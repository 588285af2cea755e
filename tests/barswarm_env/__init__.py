"""Tests of barswarm_env."""
