"""Registration with PettingZoo's environment registry (PettingZoo >= 1.27).

``pettingzoo.make("parallel", "barswarm/barswarm_v0", n_bars=5)`` then works;
on older PettingZoo versions, which have no registry, this is a no-op.
"""

ENV_ID = "barswarm/barswarm_v0"


def register_envs() -> bool:
    """Register the AEC and parallel entry points; return False if no registry exists."""
    try:
        from pettingzoo import register
        from pettingzoo.env_registry.registration import aec_registry, parallel_registry
    except ImportError:
        return False
    if ENV_ID not in parallel_registry:
        register("parallel", ENV_ID, entry_point="barswarm_env.barswarm_v0:parallel_env")
    if ENV_ID not in aec_registry:
        register("aec", ENV_ID, entry_point="barswarm_env.barswarm_v0:env")
    return True
