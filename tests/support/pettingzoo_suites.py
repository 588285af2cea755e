"""PettingZoo's own API, seed and max-cycles tests on one barswarm setting (the outside oracle for the API)."""

import types
import warnings

from pettingzoo.test import max_cycles_test, parallel_api_test, parallel_seed_test

from barswarm_env import barswarm_v0


def run_pettingzoo_suites(kwargs: dict, api_cycles: int, seed_cycles: int) -> None:
    """``parallel_api_test``, ``parallel_seed_test`` and ``max_cycles_test`` on ``parallel_env(**kwargs)``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # infinite Box bounds are by design
        parallel_api_test(barswarm_v0.parallel_env(**kwargs), num_cycles=api_cycles)
        parallel_seed_test(lambda: barswarm_v0.parallel_env(**kwargs), num_cycles=seed_cycles)
        mod = types.SimpleNamespace(
            parallel_env=lambda **kw: barswarm_v0.parallel_env(**kwargs, **kw),
            env=lambda **kw: barswarm_v0.env(**kwargs, **kw),
        )
        max_cycles_test(mod)
