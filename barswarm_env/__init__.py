"""barswarm: a PettingZoo environment of bar-shaped robots that aggregate (Carpio et al.).

``from barswarm_env import barswarm_v0`` is the entry point; the config, the
observation slices and the geometry are re-exported here.
"""

from . import barswarm_v0  # noqa: E402  (after the classes it wraps)
from .actions import ActionOutOfBoundsWarning
from .config import BarSwarmConfig
from .construction import make_config
from .env import BarSwarmParallelEnv
from .errors import ResetNeeded
from .observations import NEIGHBOR, ObservationLayout
from .registration import ENV_ID, register_envs

__version__ = "0.1.0"
__all__ = [
    "ActionOutOfBoundsWarning",
    "BarSwarmConfig",
    "BarSwarmParallelEnv",
    "ENV_ID",
    "NEIGHBOR",
    "ObservationLayout",
    "ResetNeeded",
    "barswarm_v0",
    "make_config",
    "register_envs",
]

register_envs()
