"""Tests of training.core."""
