"""Tests of training.rllib."""
