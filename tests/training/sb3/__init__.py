"""Tests of training.sb3."""
