"""capacity: the memory estimate follows the topology's order and bounds measured peaks; check_fits refuses up front."""

import json
import os
import re
import subprocess
import sys

import pytest

import barswarm_env
from barswarm_env import capacity, kernels, make_config
from tests.support.hang import HANG_TIMEOUT  # noqa: E402

GIB = 2**30
BACKENDS = ["numpy", "numba"] if kernels.AVAILABLE else ["numpy"]


@pytest.mark.parametrize("kwargs", [{"n_bars": 100_000}, {"n_bars": 10**6, "topology": "random"}])
def test_construction_refuses_what_cannot_fit_on_this_machine(kwargs):
    physical = capacity.physical_memory_bytes()
    with pytest.raises(ValueError, match=f"n_bars={kwargs['n_bars']} with topology=.*{physical / 1e9:.3g} GB"):
        barswarm_env.barswarm_v0.parallel_env(**kwargs)
    barswarm_env.barswarm_v0.parallel_env(n_bars=100_000, topology="proximity", spawn_size=1900.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_config_that_cannot_fit_is_refused_naming_its_fields(backend):
    cfg = make_config(n_bars=100_000)  # complete: 5e9 pairs
    with pytest.raises(ValueError) as err:
        capacity.check_fits(cfg, physical_bytes=64 * GIB, backend=backend)
    msg = str(err.value)
    assert "n_bars=100000" in msg and "topology='complete'" in msg
    estimate = float(re.search(r"about ([0-9.e+]+) GB", msg).group(1))
    assert estimate == pytest.approx(capacity.estimated_bytes(cfg, backend) / 1e9, rel=1e-2)
    assert "68.7 GB of physical memory" in msg  # 64 GiB
    assert "proximity" in msg  # the way out


def test_the_default_is_this_machines_physical_memory():
    physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert capacity.physical_memory_bytes() == physical
    capacity.check_fits(make_config(n_bars=10))
    with pytest.raises(ValueError, match=f"{physical / 1e9:.3g} GB of physical memory"):
        capacity.check_fits(make_config(n_bars=10**6, topology="random"))


@pytest.mark.parametrize("backend", BACKENDS)
def test_proximity_at_100000_bars_is_accepted(backend):
    cfg = make_config(n_bars=100_000, topology="proximity", spawn_size=600.0)
    capacity.check_fits(cfg, physical_bytes=16 * GIB, backend=backend)
    assert capacity.estimated_bytes(cfg, backend) < 8 * GIB


@pytest.mark.parametrize("topology, order", [("proximity", 2.0), ("ring", 2.0), ("complete", 4.0), ("random", 4.0)])
def test_estimate_grows_with_the_topologys_order(topology, order):
    sizes = (10**5, 2 * 10**5)
    small, big = (capacity.estimated_bytes(make_config(n_bars=n, topology=topology), "numpy") for n in sizes)
    assert big / small == pytest.approx(order, rel=0.05)


def test_packed_neighbors_is_capped_by_n_and_grows_with_the_radius():
    assert capacity.packed_neighbors(make_config(n_bars=5, topology="proximity")) == 4
    near = capacity.packed_neighbors(make_config(n_bars=10**6, topology="proximity", interaction_radius=0.5))
    far = capacity.packed_neighbors(make_config(n_bars=10**6, topology="proximity", interaction_radius=2.0))
    assert 0 < near < far


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend='cuda' is invalid"):
        capacity.estimated_bytes(make_config(), backend="cuda")


def _measure(backend, n, topology, layout):
    root = os.path.dirname(os.path.dirname(os.path.abspath(barswarm_env.__file__)))
    env = {
        **os.environ,
        "BARSWARM_BACKEND": backend,
        "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH")))),
    }
    cmd = [sys.executable, "-m", "benchmarks.bench_memory", "--worker", json.dumps([n, topology, layout])]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=root, check=True, timeout=HANG_TIMEOUT)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's VmHWM")
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("topology, n, layout", [("complete", 1500, "spawn"), ("proximity", 3000, "packed")])
def test_estimate_bounds_the_measured_peak(backend, topology, n, layout):
    """The step's measured peak RSS growth (a subprocess) is below the estimate, by less than 5x."""
    row = _measure(backend, n, topology, layout)
    assert row["backend"] == backend
    assert 0 < row["peak_growth_mb"] <= row["estimate_mb"] <= 5 * row["peak_growth_mb"]


def test_bench_memory_writes_json(tmp_path):
    root = os.path.dirname(os.path.dirname(os.path.abspath(barswarm_env.__file__)))
    out = tmp_path / "mem.json"
    cmd = [sys.executable, "-m", "benchmarks.bench_memory", "--complete", "200", "--random", "", "--proximity", "200"]
    cmd += ["--world", "50", "--backends", "numpy", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=root, timeout=HANG_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert [(r["topology"], r["layout"]) for r in result["rows"]] == [
        ("complete", "spawn"), ("proximity", "spawn"), ("proximity", "packed")
    ]  # fmt: skip
    assert all(r["peak_growth_mb"] >= 0 and r["backend"] == "numpy" for r in result["rows"])
    assert [w["embodiment"] for w in result["world"]] == ["bar", "unicycle"]


@pytest.mark.parametrize("n", [2**27, 2**40, 2**63, 10**20])
def test_sized_kwargs_of_a_huge_swarm_is_refused_by_the_capacity_check_before_any_allocation(n):
    import tracemalloc

    from barswarm_env.sizing import sized_kwargs

    tracemalloc.start()
    try:
        # refused by the memory check, or first by the spawn square's float resolution (the sized spawn_size)
        refusal = rf"n_bars={n} with topology='complete' is too large for this machine|spawn_size=.* is invalid"
        with pytest.raises(ValueError, match=refusal):
            barswarm_env.barswarm_v0.parallel_env(**sized_kwargs(n))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 10 * 2**20  # no per-bar array was allocated (2**27 bars would take 1 GiB)


def test_sized_kwargs_accepts_numpy_ints_as_the_config_does():
    import numpy as np

    from barswarm_env.sizing import sized_kwargs

    assert sized_kwargs(np.int64(5)) == sized_kwargs(5)
    assert type(sized_kwargs(np.int64(5))["n_bars"]) is int
    assert make_config(**sized_kwargs(np.int64(5))).n_bars == 5


@pytest.mark.parametrize("backend", BACKENDS)
def test_envs_that_run_at_once_are_checked_together(backend):
    cfg = make_config(n_bars=1000)
    one = capacity.estimated_bytes(cfg, backend)
    physical = int(3 * one)  # half of it holds one env and not two
    capacity.check_fits(cfg, physical_bytes=physical, backend=backend)
    capacity.check_fits(cfg, physical_bytes=physical, backend=backend, envs=1)
    with pytest.raises(ValueError) as err:
        capacity.check_fits(cfg, physical_bytes=physical, backend=backend, envs=2)
    msg = str(err.value)
    assert "n_bars=1000" in msg and "2 envs at once need about" in msg and "fewer than 2 envs" in msg
    estimate = float(re.search(r"about ([0-9.e+]+) GB", msg).group(1))
    assert estimate == pytest.approx(2 * one / 1e9, rel=1e-2)


@pytest.mark.parametrize("bad, error", [(0, ValueError), (-1, ValueError), (2.0, TypeError), (True, TypeError)])
def test_the_envs_count_must_be_a_positive_int(bad, error):
    with pytest.raises(error, match=f"envs={bad!r} is invalid: must be an int >= 1"):
        capacity.check_fits(make_config(n_bars=10), envs=bad)
