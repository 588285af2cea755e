"""How much memory one env needs, estimated from its config, and an up-front refusal of what cannot fit.

``estimated_bytes(config)`` is the resident memory an env of this config reaches
at its per-step peak: the physics world (O(N)), the interaction graph and one
step's temporaries (pair distances, J shares, observations). The graph decides
the order: ``complete`` and ``random`` hold O(N^2) pairs by nature (every pair
is an edge, or is drawn once per reset); ``ring`` and ``proximity`` are O(N).
For ``proximity`` the estimate assumes the densest layout bars can take, the
aggregate the swarm is driven to: parallel bars touching side by side, one per
``(2 h + 2 r) x 2 r``. The constants are peak-RSS measurements of
``python -m benchmarks.bench_memory`` (table and command in docs/memory.md);
the estimate is meant to be an upper bound within a small factor.

``check_fits(config, envs=k)`` raises ``ValueError`` when k envs' estimate exceeds
``MEMORY_FRACTION`` of the machine's physical memory (k > 1: envs that run at once, e.g. in
worker processes). It is a property of the machine, not of the config: the env's constructor
calls it (k = 1), before it allocates anything per bar.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import BarSwarmConfig

#: check_fits refuses a config whose estimate exceeds this fraction of physical memory
#: (the rest is left to the OS, the learner and other processes).
MEMORY_FRACTION = 0.5
#: Peak bytes per graph pair in one step, by backend: the edge list, distances, J shares
#: and (numpy) the neighbour sort or the dense matrix. Measured with ``complete``.
PAIR_BYTES = {"numpy": 90, "numba": 90}
#: Peak bytes per proximity candidate pair (midpoints within radius + h_i + h_j), by backend:
#: the grid join, the candidate list and the edges kept. Measured on the packed layout.
CANDIDATE_BYTES = {"numpy": 100, "numba": 75}
#: Peak bytes per bar of one step besides the pairs (state, observations, per-bar temporaries).
STEP_BYTES_PER_BAR = {"numpy": 2_000, "numba": 1_000}
#: Peak bytes of one step whatever N: the numpy path's blocks of pairs (snapshot.PAIR_BLOCK,
#: graph.CANDIDATE_BLOCK) and their temporaries.
STEP_FIXED_BYTES = {"numpy": 30_000_000, "numba": 5_000_000}


def world_bytes_per_bar(config: BarSwarmConfig) -> int:
    """Resident bytes per bar of the pymunk world (bodies, shapes, joints) of the config's embodiment:
    ``Embodiment.world_bytes_per_bar``, the linear term of a fit a N + c N^2 to make_world at
    N = 250 ... 2000 (docs/memory.md)."""
    return config.embodiment_model.world_bytes_per_bar


def pair_count(config: BarSwarmConfig) -> int:
    """Pairs a step handles, at most: every pair for ``complete`` and ``random`` (whose draw at reset
    visits every pair, and whose graph may hold most of them), N for ``ring``, and for ``proximity``
    the candidates at the densest packing."""
    n = config.n_bars
    if config.topology in ("complete", "random"):
        return n * (n - 1) // 2
    if config.topology == "ring":
        return n
    return n * packed_neighbors(config) // 2


def packed_neighbors(config: BarSwarmConfig) -> int:
    """Most other bars whose midpoints can lie within ``interaction_radius + 2 max(h)`` of a bar.

    Bars do not overlap, so each covers at least ``(2 h_min + 2 r) x 2 r``; the disc of
    the candidate reach (plus half a bar's footprint at its rim) holds at most its area
    over that. Capped at N - 1.
    """
    h = np.asarray(config.half_length, dtype=float)  # one value or one per bar: no (n_bars,) copy
    r = config.bar_radius
    reach = config.interaction_radius + 2.0 * float(h.max())
    footprint = (2.0 * float(h.min()) + 2.0 * r) * 2.0 * r
    disc = math.pi * (reach + float(h.max()) + r) ** 2
    return int(min(config.n_bars - 1, math.ceil(disc / footprint)))


def estimated_bytes(config: BarSwarmConfig, backend: str | None = None) -> int:
    """Estimated peak resident bytes of an env with ``config`` (above the interpreter and imports).

    ``backend`` is ``"numpy"`` or ``"numba"``; None means the one the env would use
    (``snapshot.backend_name``: numba if installed, unless BARSWARM_BACKEND=numpy).
    """
    if backend is None:
        from .snapshot import backend_name  # lazily: snapshot imports config

        backend = backend_name()
    if backend not in PAIR_BYTES:
        raise ValueError(f"backend={backend!r} is invalid: must be one of {tuple(PAIR_BYTES)}")
    n = config.n_bars
    total = STEP_FIXED_BYTES[backend] + n * (world_bytes_per_bar(config) + STEP_BYTES_PER_BAR[backend])
    if config.topology == "proximity":
        total += pair_count(config) * CANDIDATE_BYTES[backend]
    else:
        total += pair_count(config) * PAIR_BYTES[backend]
    return int(total)


def physical_memory_bytes() -> int:
    """The machine's physical memory (``SC_PHYS_PAGES * SC_PAGE_SIZE``)."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_fits(
    config: BarSwarmConfig, physical_bytes: int | None = None, backend: str | None = None, envs: int = 1
) -> None:
    """Raise ``ValueError`` if ``envs`` envs of ``config`` at once (``envs`` x ``estimated_bytes(config)``)
    exceed ``MEMORY_FRACTION`` of physical memory.

    ``physical_bytes`` defaults to this machine's (``physical_memory_bytes()``); ``envs`` counts the envs of
    this config that run at the same time (e.g. one per worker process), 1 for the env's own check.
    """
    if isinstance(envs, bool) or not isinstance(envs, int):
        raise TypeError(f"envs={envs!r} is invalid: must be an int >= 1 (the envs of this config that run at once)")
    if envs < 1:
        raise ValueError(f"envs={envs!r} is invalid: must be an int >= 1 (the envs of this config that run at once)")
    physical = physical_memory_bytes() if physical_bytes is None else int(physical_bytes)
    need = envs * estimated_bytes(config, backend)
    if need > MEMORY_FRACTION * physical:
        if config.topology in ("complete", "random"):
            hint = "lower n_bars, or use topology='proximity' or 'ring' (memory O(N) instead of O(N^2))"
        else:
            hint = "lower n_bars"
        if envs > 1:
            hint += f", or run fewer than {envs} envs of this size at once"
        size = f"{need / 1e9:.3g} GB"
        who = f"an env needs about {size} at its" if envs == 1 else f"{envs} envs at once need about {size} at their"
        raise ValueError(
            f"n_bars={config.n_bars!r} with topology={config.topology!r} is too large for this machine: "
            f"{who} per-step peak (estimate), more than "
            f"{MEMORY_FRACTION:g} of the {physical / 1e9:.3g} GB of physical memory; {hint}"
        )
