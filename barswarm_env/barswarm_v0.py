"""barswarm_v0: the versioned public face of the environment (PettingZoo module convention).

``parallel_env(**kwargs)`` is the native ``ParallelEnv``; ``env(**kwargs)`` the
AEC version (``parallel_to_aec`` plus PettingZoo's usual order-enforcing and
bounds wrappers); ``raw_env`` the unwrapped AEC class. Keywords are
``render_mode``, ``config`` and any ``BarSwarmConfig`` field.
"""

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from .env import BarSwarmParallelEnv

__all__ = ["env", "parallel_env", "raw_env", "ParallelEnv"]

ParallelEnv = BarSwarmParallelEnv


def parallel_env(**kwargs) -> BarSwarmParallelEnv:
    """The native PettingZoo ParallelEnv."""
    return BarSwarmParallelEnv(**kwargs)


def raw_env(**kwargs):
    """AEC version without the safety wrappers."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs):
    """AEC version with PettingZoo's standard wrappers."""
    aec = raw_env(**kwargs)
    aec = wrappers.ClipOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
