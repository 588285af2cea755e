"""Peak memory of one env step (graph + snapshot) against ``capacity.estimated_bytes``.

Each row runs in a fresh subprocess with BARSWARM_BACKEND set, builds the topology's
graph and a state, runs the backend's snapshot twice and reports how much the peak
resident set (``peak_rss``: VmHWM, the kernel's high-water mark of resident pages) grew, from just before the graph
to after the steps; numba's compilation is done on a tiny config first, so it is in
the baseline. Layouts: ``spawn`` (uniform in the spawn square of side
6 m * sqrt(N / 10), the paper's density) and ``packed`` (parallel bars touching side by
side, the densest layout and the one ``capacity`` assumes for proximity). The physics
world is measured on its own (``physics.make_world``, rows "world"), for
``Embodiment.world_bytes_per_bar`` (``capacity.world_bytes_per_bar``).

    python -m benchmarks.bench_memory
    python -m benchmarks.bench_memory --complete 1000 --random '' --proximity 1000 --world '' --backends numba

Prints a readable table, then the JSON (also written to --out). Never asserts.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

from .report import emit_json, machine

PAPER_SPAWN, PAPER_N = 6.0, 10


def _layout_state(cfg, layout: str, rng):
    import numpy as np

    n = cfg.n_bars
    st = np.zeros((n, 6))
    if layout == "spawn":
        st[:, :2] = rng.uniform(-cfg.spawn_size / 2, cfg.spawn_size / 2, (n, 2))
        st[:, 2] = rng.uniform(-math.pi / 2, math.pi / 2, n)
    else:  # packed: vertical bars 2r apart in x, 2h + 2r apart in y, in a square block
        h, r = float(cfg.half_lengths.max()), cfg.bar_radius
        cols = int(math.ceil(math.sqrt(n * (2 * h + 2 * r) / (2 * r))))
        k = np.arange(n)
        st[:, 0] = (k % cols) * 2 * r
        st[:, 1] = (k // cols) * (2 * h + 2 * r)
        st[:, 2] = math.pi / 2
    st[:, 3:] = rng.normal(0, 0.1, (n, 3))
    return st


def peak_rss() -> int:
    """Peak resident bytes of this process: VmHWM of /proc/self/status, else ru_maxrss.

    ru_maxrss survives fork and exec on Linux, so a child of a large process would report
    its parent's size; VmHWM belongs to the process's own address space.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024  # kB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux


def worker(n: int, topology: str, layout: str) -> dict:
    """Measure one row in this process (called in a subprocess by ``main``)."""
    import numpy as np

    from barswarm_env import capacity, graph, make_config
    from barswarm_env.observations import ObservationLayout
    from barswarm_env.snapshot import backend_name, make_backend

    cfg = make_config(n_bars=n, topology=topology, spawn_size=PAPER_SPAWN * math.sqrt(n / PAPER_N))
    rng = np.random.default_rng(0)
    warm = make_config(n_bars=80, topology=topology)  # compile numba kernels outside the measurement
    wb = make_backend(warm, ObservationLayout(warm.n_slots))
    wb.snapshot(_layout_state(warm, "spawn", rng), graph.static_edges(warm, rng))
    state = _layout_state(cfg, layout, rng)
    backend = make_backend(cfg, ObservationLayout(cfg.n_slots))
    before = peak_rss()
    static = graph.static_edges(cfg, rng)
    t0 = time.perf_counter()
    for _ in range(2):
        snap = backend.snapshot(state, static)
    seconds = (time.perf_counter() - t0) / 2
    growth = peak_rss() - before
    estimate = capacity.estimated_bytes(cfg) - n * capacity.world_bytes_per_bar(cfg)
    return {
        "backend": backend_name(),
        "topology": topology,
        "layout": layout,
        "n_bars": n,
        "edges": int(len(snap.edges)),
        "pairs_estimated": capacity.pair_count(cfg),
        "peak_growth_mb": growth / 1e6,
        "estimate_mb": estimate / 1e6,
        "estimate_over_measured": estimate / max(growth, 1),
        "snapshot_s": seconds,
    }


def world_worker(n: int, embodiment: str) -> dict:
    """Peak RSS growth of building the pymunk world alone (``physics.make_world``)."""
    from barswarm_env import make_config
    from barswarm_env.physics import make_world

    cfg = make_config(n_bars=n, embodiment=embodiment, spawn_size=PAPER_SPAWN * math.sqrt(n / PAPER_N))
    before = peak_rss()
    make_world(cfg)
    growth = peak_rss() - before
    return {"embodiment": embodiment, "n_bars": n, "world_growth_mb": growth / 1e6, "bytes_per_bar": growth / n}


def run_row(backend: str, n: int, topology: str, layout: str) -> dict:
    env = {**os.environ, "BARSWARM_BACKEND": backend}
    cmd = [sys.executable, "-m", "benchmarks.bench_memory", "--worker", json.dumps([n, topology, layout])]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        return {"backend": backend, "topology": topology, "layout": layout, "n_bars": n, "error": tail[0]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def format_row(r: dict) -> str:
    head = f"{r['backend']:>6} {r['topology']:>9} {r['layout']:>6} {r['n_bars']:>7}"
    if "error" in r:
        return f"{head}  ERROR {r['error']}"
    return (
        f"{head} {r['edges']:>10,} {r['peak_growth_mb']:>10.1f} {r['estimate_mb']:>10.1f} "
        f"{r['estimate_over_measured']:>7.2f} {r['snapshot_s']:>8.3f}"
    )


HEADER = (
    f"{'backend':>6} {'topology':>9} {'layout':>6} {'N':>7} {'edges':>10} {'peak MB':>10} {'est. MB':>10} "
    f"{'est/meas':>7} {'step s':>8}"
)


def _sizes(text: str) -> list[int]:
    return [int(s) for s in text.split(",") if s]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--complete", default="1000,2000,4000", help="comma-separated N for topology complete")
    p.add_argument("--proximity", default="1000,10000,30000", help="comma-separated N for topology proximity")
    p.add_argument("--random", default="2000", help="comma-separated N for topology random")
    p.add_argument("--backends", default="numpy,numba", help="comma-separated: numpy, numba")
    p.add_argument("--out", default=None, help="also write the JSON here")
    p.add_argument("--world", default="250,500,1000,2000", help="comma-separated N for the world alone")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--world-worker", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(*json.loads(args.worker))))
        return 0
    if args.world_worker:
        print(json.dumps(world_worker(*json.loads(args.world_worker))))
        return 0
    plan = [("complete", n, "spawn") for n in _sizes(args.complete)]
    plan += [("random", n, "spawn") for n in _sizes(args.random)]
    plan += [("proximity", n, layout) for n in _sizes(args.proximity) for layout in ("spawn", "packed")]
    print(HEADER, file=sys.stderr, flush=True)
    rows = []
    for backend in args.backends.split(","):
        for topology, n, layout in plan:
            rows.append(run_row(backend, n, topology, layout))
            print(format_row(rows[-1]), file=sys.stderr, flush=True)
    worlds = []
    for embodiment in ("bar", "unicycle"):
        for n in _sizes(args.world):
            cmd = [sys.executable, "-m", "benchmarks.bench_memory", "--world-worker", json.dumps([n, embodiment])]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            worlds.append(
                json.loads(proc.stdout.strip().splitlines()[-1])
                if proc.returncode == 0
                else {"embodiment": embodiment, "n_bars": n, "error": proc.stderr.strip()[-200:]}
            )
    print(HEADER)
    for r in rows:
        print(format_row(r))
    print(f"{'world':>6} {'embod.':>9} {'N':>7} {'peak MB':>10} {'B/bar':>8}")
    for w in worlds:
        if "error" in w:
            print(f"{'world':>6} {w['embodiment']:>9} {w['n_bars']:>7}  ERROR {w['error']}")
        else:
            mb, per_bar = w["world_growth_mb"], w["bytes_per_bar"]
            print(f"{'world':>6} {w['embodiment']:>9} {w['n_bars']:>7} {mb:>10.1f} {per_bar:>8.0f}")
    emit_json({"machine": machine(), "rows": rows, "world": worlds}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
