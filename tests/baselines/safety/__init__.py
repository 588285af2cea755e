"""Tests of baselines.safety."""
