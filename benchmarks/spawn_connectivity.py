"""How often the proximity topology starts with no edges, or disconnected, from the seeded spawn.

For each N it resets ``barswarm_v0.parallel_env(topology="proximity", n_bars=N)``
with seeds 0 .. resets - 1, with and without ``spawn_connected``, and counts the
resets whose interaction graph has no edge, those whose graph is not
connected (scipy's ``connected_components`` of ``env.adjacency``), and the
fraction of bars that start with no neighbour (they observe nothing). Defaults
otherwise (spawn_size 6 m, interaction_radius 1 m).

    python -m benchmarks.spawn_connectivity                       # N = 3, 5, 10; 100 resets each
    python -m benchmarks.spawn_connectivity --sizes 3 --resets 20 --out spawn.json

Prints the JSON (also written to --out). Never asserts.
"""

from __future__ import annotations

import argparse
import time

from scipy.sparse.csgraph import connected_components

from barswarm_env import barswarm_v0

from .report import emit_json, machine

DEFAULT_SIZES = (3, 5, 10)
DEFAULT_RESETS = 100


def count(n: int, resets: int, connected: bool) -> dict:
    env = barswarm_v0.parallel_env(topology="proximity", n_bars=n, spawn_connected=connected)
    no_edges = disconnected = isolated = 0
    for seed in range(resets):
        env.reset(seed=seed)
        no_edges += len(env.edges) == 0
        disconnected += connected_components(env.adjacency, directed=False)[0] > 1
        isolated += int((env.adjacency.sum(axis=1) == 0).sum())
    return {
        "n_bars": n,
        "spawn_connected": connected,
        "resets": resets,
        "no_edges": no_edges,
        "disconnected": disconnected,
        "isolated_bar_fraction": round(isolated / (n * resets), 3),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    parser.add_argument("--resets", type=int, default=DEFAULT_RESETS)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rows = [count(n, args.resets, connected) for n in args.sizes for connected in (False, True)]
    emit_json({"machine": machine(), "seconds": round(time.perf_counter() - start, 2), "rows": rows}, args.out)


if __name__ == "__main__":
    main()
