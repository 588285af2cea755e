"""barswarm_v0: the versioned public face of the environment (PettingZoo module convention).

``parallel_env(**kwargs)`` is the native ``ParallelEnv``; ``env(**kwargs)`` the
AEC version (``parallel_to_aec`` plus PettingZoo's order-enforcing wrapper and
``ActionCheckWrapper``); ``raw_env`` the unwrapped AEC class. Keywords are
``render_mode``, ``config`` and any ``BarSwarmConfig`` field.

PettingZoo's ``ClipOutOfBoundsWrapper`` is not used: it logs a line for every
action its ``Box.contains`` refuses (every float64 action, in range or not), and
it would let string or complex actions through. Out-of-range actions are clipped
by the parallel env itself, so both forms clip and warn the same way (once per
episode, ``ActionOutOfBoundsWarning``).
"""

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from .actions import check_action
from .env import BarSwarmParallelEnv

__all__ = ["env", "parallel_env", "raw_env", "ParallelEnv", "ActionCheckWrapper"]

ParallelEnv = BarSwarmParallelEnv


class ActionCheckWrapper(wrappers.BaseWrapper):
    """Checks each AEC turn's action when it is given, naming the agent; passes on a float64 copy.

    Dtype, shape and finiteness are checked as by the parallel env's ``step`` (the
    ``TypeError`` / ``ValueError`` it would raise at the last agent's turn comes at the
    offending agent's own turn instead). The copy keeps a caller who refills one
    buffer for every agent from changing actions already given. Clipping and its
    warning are left to the parallel env.
    """

    def step(self, action) -> None:
        agent = self.agent_selection
        if action is not None:
            action = check_action(agent, action, self.action_space(agent).shape[0])
        elif not (self.terminations[agent] or self.truncations[agent]):
            raise TypeError(f"action for {agent} is None (dtype object): only a finished agent steps with None")
        super().step(action)

    def __str__(self) -> str:
        return str(self.env)


def parallel_env(**kwargs) -> BarSwarmParallelEnv:
    """The native PettingZoo ParallelEnv."""
    return BarSwarmParallelEnv(**kwargs)


def raw_env(**kwargs):
    """AEC version without the safety wrappers."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs):
    """AEC version with PettingZoo's order-enforcing wrapper and barswarm's action check."""
    return wrappers.OrderEnforcingWrapper(ActionCheckWrapper(raw_env(**kwargs)))
