"""The evaluation in worker processes (``--workers``, ``baselines.evaluation.workers``): the serial run's results.

Oracle: the serial run (``workers=1``) of the same plan and seeds, compared bit for bit (metric
records, every time series, and every file ``barswarm-eval`` writes, the PNGs included).
"""

import multiprocessing
import os
import subprocess
import sys

import pytest

from barswarm_env import make_config
from baselines.evaluation import Entry, EpisodeError, evaluate, named_entry
from baselines.evaluation.options import DEFAULT_MAX_WORKERS, build_parser, default_workers
from baselines.evaluation.rollout import check_plan_fits, envs_at_once
from baselines.evaluation.workers import can_fork, check_workers, in_order
from baselines.policies import make_policy
from tests.support.hang import HANG_TIMEOUT

needs_fork = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="worker processes are forked: this system cannot fork"
)

POLICIES = ("expert", "random", "point_mass")


@pytest.fixture(autouse=True)
def _forkable(monkeypatch):
    """Forking is refused while torch is loaded (another test of the session may have imported it): these
    tests fork workers that never call torch, so they hide it, and the forked path is the one tested."""
    monkeypatch.delitem(sys.modules, "torch", raising=False)


def _plan(max_cycles=40):
    config = make_config(max_cycles=max_cycles)
    return [(config, [named_entry(p) for p in POLICIES]), (make_config(n_bars=4, max_cycles=30), [named_entry("idle")])]


def _same_episodes(a, b):
    assert [e.row for e in a] == [e.row for e in b]
    for x, y in zip(a, b):
        assert x.row["policy"] == y.row["policy"]
        assert set(x.record.series) == set(y.record.series)
        for key, series in x.record.series.items():
            assert series.tobytes() == y.record.series[key].tobytes(), key
        assert x.record.distance_to_first.tobytes() == y.record.distance_to_first.tobytes()


@needs_fork
def test_forked_episodes_are_the_serial_ones_bit_for_bit():
    seeds = [200, 201]
    assert can_fork()  # the forked path is the one compared
    serial, logged = evaluate(_plan(), seeds, workers=1), []
    forked = evaluate(_plan(), seeds, log=logged.append, workers=2)
    assert len(forked) == (len(POLICIES) + 1) * len(seeds)
    _same_episodes(serial, forked)
    assert [e.row for e in logged] == [e.row for e in serial]  # the log sees them in the serial order


def _job(value):
    return value, os.getpid()


@needs_fork
def test_in_order_keeps_the_jobs_order_and_runs_them_in_other_processes():
    from functools import partial

    jobs = [partial(_job, k) for k in range(7)]
    results = list(in_order(jobs, 3))
    assert [v for v, _ in results] == list(range(7))
    assert all(pid != os.getpid() for _, pid in results)
    assert [v for v, pid in in_order(jobs, 1)] == list(range(7))
    assert {pid for _, pid in in_order(jobs, 1)} == {os.getpid()}


def test_with_torch_loaded_the_jobs_run_here(monkeypatch):
    """torch's thread pool does not survive a fork: with it imported, nothing is forked (a stand-in module)."""
    import types
    from functools import partial

    monkeypatch.setitem(sys.modules, "torch", types.ModuleType("torch"))
    assert not can_fork()
    results = list(in_order([partial(_job, k) for k in range(3)], 2))
    assert results == [(0, os.getpid()), (1, os.getpid()), (2, os.getpid())]


def _failing(after: int):
    """A policy whose episodes fail from seed 200 + ``after`` on (its build raises)."""

    def build(env, seed):
        if seed >= 200 + after:
            raise RuntimeError(f"broken from seed {seed}")
        return make_policy("idle", env, seed)

    return Entry("broken", build)


@needs_fork
@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_entry_keeps_the_finished_episodes(workers):
    config = make_config(max_cycles=20)
    plan = [(config, [named_entry("idle"), _failing(after=1), named_entry("random")])]
    with pytest.raises(EpisodeError) as info:
        evaluate(plan, [200, 201], workers=workers)
    assert str(info.value) == "episode of policy 'broken' from seed 201 failed: RuntimeError: broken from seed 201"
    finished = [(e.row["policy"], e.row["seed"]) for e in info.value.episodes]
    assert finished == [("idle", 200), ("idle", 201), ("broken", 200)]


@pytest.mark.parametrize("bad, error", [(0, ValueError), (-2, ValueError), ("2", TypeError), (True, TypeError)])
def test_bad_worker_counts_are_refused(bad, error):
    with pytest.raises(error, match="workers"):
        check_workers(bad)
    with pytest.raises(error, match="workers"):
        evaluate(_plan(), [200], workers=bad)


def _eval(out, *args):
    cmd = [sys.executable, "-m", "baselines.evaluate", "--episodes", "2", "--env", "max_cycles=60", "--no-progress"]
    return subprocess.run([*cmd, "--out", str(out), *args], capture_output=True, text=True, timeout=HANG_TIMEOUT)


@needs_fork
def test_the_main_job_writes_the_same_files_with_two_workers(tmp_path):
    serial, forked = tmp_path / "serial", tmp_path / "forked"
    a, b = _eval(serial, "--workers", "1"), _eval(forked, "--workers", "2")
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    assert a.stdout.replace(str(serial), "OUT") == b.stdout.replace(str(forked), "OUT")
    names = sorted(p.name for p in serial.iterdir())
    assert names == sorted(p.name for p in forked.iterdir())
    assert {"fig1_expert.png", "comparison.png", "summary.json", "episodes.jsonl"} <= set(names)
    for name in names:
        assert (serial / name).read_bytes() == (forked / name).read_bytes(), name


def test_the_main_job_refuses_zero_workers_in_one_line_before_touching_out(tmp_path):
    out = tmp_path / "out"
    proc = _eval(out, "--workers", "0")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "--workers=0 is invalid: must be >= 1" in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("cpus, expected", [({0}, 1), ({0, 1}, 2), (set(range(8)), DEFAULT_MAX_WORKERS)])
def test_the_default_worker_count_is_at_most_the_cpus_this_process_may_use(monkeypatch, cpus, expected):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: cpus, raising=False)
    assert default_workers() == expected
    assert build_parser().parse_args([]).workers == expected


def test_without_an_affinity_mask_the_default_follows_the_cpu_count(monkeypatch):
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: None)  # cpu_count may not know: one worker
    assert default_workers() == 1
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    assert default_workers() == DEFAULT_MAX_WORKERS


def _memory_for_one_env(monkeypatch, config):
    """This machine's physical memory made three estimates of ``config``'s env: one fits, two do not."""
    from barswarm_env import capacity

    monkeypatch.setattr(capacity, "physical_memory_bytes", lambda: int(3 * capacity.estimated_bytes(config)))


@needs_fork
def test_a_plan_whose_envs_do_not_fit_together_is_refused_before_any_episode(monkeypatch):
    plan = _plan()
    _memory_for_one_env(monkeypatch, plan[0][0])
    ran = []
    with pytest.raises(ValueError, match=r"--workers 2: .*2 envs at once need about .*--workers 1 runs one env"):
        evaluate(plan, [200], log=ran.append, workers=2)
    assert ran == []
    assert len(evaluate(plan, [200], workers=1)) == 4  # one at a time fits


def test_a_serial_run_is_not_refused_for_its_workers(monkeypatch):
    plan = _plan()
    _memory_for_one_env(monkeypatch, plan[0][0])
    monkeypatch.setitem(sys.modules, "torch", object())  # torch loaded: the evaluation runs in this process
    assert envs_at_once(plan, 2) == 1
    check_plan_fits(plan, 2)


@needs_fork
@pytest.mark.parametrize("mode", [["--sizes", "3,6"], ["--sweep", "sensing_position_noise=0,0.01"], []])
def test_the_command_refuses_workers_whose_envs_do_not_fit_in_one_line(monkeypatch, tmp_path, capsys, mode):
    from baselines.evaluation.cli import main
    from baselines.evaluation.sizes import size_config

    largest = size_config(6, {}, {}) if "--sizes" in mode else make_config()
    _memory_for_one_env(monkeypatch, largest)
    out = tmp_path / "out"
    argv = ["--policies", "idle,random", "--episodes", "1", "--no-progress", "--workers", "2", "--out", str(out)]
    assert main([*argv, *mode]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "2 envs at once need about" in err and "--workers 1" in err, err
    assert not out.exists()
