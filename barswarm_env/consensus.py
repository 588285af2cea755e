"""Consensus modes: the orientation term phi of the potential, one registry for every user.

J's edge term is k_c phi(theta_i - theta_j). Each mode gives phi, the torque
-dphi/dtheta_i the law applies (as a function of theta_j - theta_i), and the code
the compiled kernel (``kernels._phi``) branches on. The config's choices, the numpy
reference (``metrics``), the kernels and the expert all read this table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ConsensusMode:
    name: str
    #: Branch of ``kernels._phi`` that computes the same phi.
    code: int
    formula: str
    #: k_c phi(x) for x = theta_i - theta_j, as ``potential(x, k_c)``.
    potential: Callable[[np.ndarray, float], np.ndarray]
    #: -dphi/dtheta_i for x = theta_j - theta_i, as ``torque(x, k_c)``.
    torque: Callable[[np.ndarray, float], np.ndarray]


PAPER, NEMATIC, NONE = 0, 1, 2
MODES: dict[str, ConsensusMode] = {
    m.name: m
    for m in (
        ConsensusMode("paper", PAPER, "1 - cos x", lambda x, g: g * (1.0 - np.cos(x)), lambda x, g: g * np.sin(x)),
        ConsensusMode(
            "nematic",
            NEMATIC,
            "(1 - cos 2x) / 4",
            lambda x, g: g * 0.25 * (1.0 - np.cos(2.0 * x)),
            lambda x, g: g * 0.5 * np.sin(2.0 * x),
        ),
        ConsensusMode("none", NONE, "0", lambda x, g: np.zeros_like(x), lambda x, g: np.zeros_like(x)),
    )
}
NAMES = tuple(MODES)


def consensus_mode(name: str) -> ConsensusMode:
    """The registered mode ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return MODES[name]
    except (KeyError, TypeError):
        raise ValueError(f"consensus={name!r} is invalid: must be one of {NAMES}") from None
