"""Tests of training.benchmarl."""
