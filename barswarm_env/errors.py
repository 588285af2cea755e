"""Exceptions of barswarm that are not plain ValueError / TypeError."""

from __future__ import annotations

import gymnasium


class ResetNeeded(gymnasium.error.ResetNeeded, AttributeError):
    """Raised when the env is stepped, rendered or read before its first ``reset()``.

    A gymnasium ``ResetNeeded`` (what gymnasium's order enforcing raises) and an
    ``AttributeError`` (so ``hasattr(env, "poses")`` is False before reset).
    """
