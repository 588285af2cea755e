"""Shared test helpers: oracles, suites, hang guards, test-only plug-ins."""
