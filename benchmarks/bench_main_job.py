"""The main job (``python -m baselines.evaluate`` with no argument but ``--out``) of two checkouts, interleaved.

Issue 25's last target: the default ``barswarm-eval``'s wall time from a warm venv, against the code at
the start of the issue's work. Each round runs the job once in checkout A and once in checkout B (the
order reversed every other round), each a fresh process in its own checkout (``PYTHONPATH`` and the
working directory its root) with the same interpreter, into a fresh temporary ``--out``. It measures each
run's wall time and its CPU time (user + system of the process and of every worker process it waited
for), and reports per checkout the median and the fastest of each, and the medians of the per-round
ratios b / a. The wall-time ratio is the target's; it is only meaningful when the machine has its cores
free (the JSON records the load average before and after), the CPU-time ratio much less disturbed by
other programs.

    python -m benchmarks.bench_main_job --a ../base --b . --a-backend numpy --rounds 3
    python -m benchmarks.bench_main_job --a ../base --b . --b-args "--workers 1"   # B serial

``--a-backend`` / ``--b-backend`` set ``BARSWARM_BACKEND`` for that checkout's runs (``numpy``: what an
install without numba runs). ``--args`` is appended to both command lines (not the main job then: for a
quick check), ``--b-args`` to B's only (A may predate the option).
One untimed warm-up run per checkout comes first (numba's cache, the OS's file cache). Prints the JSON
(``--out`` also writes it). Never asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from baselines.evaluation.command_line import OneLineParser

#: The evaluation's command, run in each checkout (its outputs go to a temporary ``--out``).
COMMAND = ("-m", "baselines.evaluate", "--no-progress")
#: Values of ``--a-backend`` / ``--b-backend``: ``BARSWARM_BACKEND`` of that checkout's runs ("" leaves it unset).
BACKENDS = ("", "auto", "numba", "numpy")


def run_once(checkout: Path, backend: str, extra: list[str], python: str) -> dict:
    """One run of the main job in ``checkout``: ``{"wall_s", "cpu_s"}`` (CPU: the process and its waited children)."""
    env = {k: v for k, v in os.environ.items() if k != "BARSWARM_BACKEND"}
    env.update(PYTHONPATH=str(checkout), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if backend:
        env["BARSWARM_BACKEND"] = backend
    with tempfile.TemporaryDirectory(prefix="bench_main_job_") as tmp:
        cmd = [python, *COMMAND, "--out", str(Path(tmp) / "out"), *extra]
        with open(Path(tmp) / "stderr", "w+b") as err:
            start = time.perf_counter()
            pid = subprocess.Popen(cmd, cwd=checkout, env=env, stdout=subprocess.DEVNULL, stderr=err).pid
            _, status, usage = os.wait4(pid, 0)  # the rusage of the job and of the workers it waited for
            wall = time.perf_counter() - start
            err.seek(0)
            message = err.read().decode(errors="replace").strip()
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise RuntimeError(f"the main job failed in {checkout} (exit {code}): {message[-2000:]}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime}


def summary(runs: list[dict]) -> dict:
    return {
        f"{stat}_{key}": fn(r[key] for r in runs)
        for key in ("wall_s", "cpu_s")
        for stat, fn in (("median", lambda v: statistics.median(list(v))), ("fastest", min))
    }


def compare(a: Path, b: Path, rounds: int, backends: dict, args: dict, python: str) -> dict:
    """``rounds`` interleaved runs of each checkout (after one warm-up each): the runs, summaries and ratios.

    ``backends`` and ``args`` (the extra arguments of each) are keyed by "a" and "b".
    """
    dirs = {"a": a, "b": b}
    for k in ("a", "b"):  # warm-up: numba's cache and the file cache, untimed
        run_once(dirs[k], backends[k], args[k], python)
    load_before = os.getloadavg()
    runs = {"a": [], "b": []}
    for r in range(rounds):
        for k in ("a", "b") if r % 2 == 0 else ("b", "a"):
            runs[k].append(run_once(dirs[k], backends[k], args[k], python))
    ratios = {
        key: statistics.median(y[key] / x[key] for x, y in zip(runs["a"], runs["b"])) for key in ("wall_s", "cpu_s")
    }
    return {
        "command": " ".join(["python", *COMMAND, "--out", "DIR"]),
        **{
            k: {"checkout": str(d), "backend": backends[k], "args": args[k], **summary(runs[k]), "runs": runs[k]}
            for k, d in dirs.items()
        },
        "ratios": {"b_over_a_wall": ratios["wall_s"], "b_over_a_cpu": ratios["cpu_s"]},
        "rounds": rounds,
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "cpu_count": os.cpu_count(),
    }


def _checkout(text: str) -> Path:
    path = Path(text).resolve()
    if not (path / "baselines" / "evaluate.py").is_file():
        raise argparse.ArgumentTypeError(f"{text!r} is not a barswarm checkout (no baselines/evaluate.py in it)")
    return path


def _rounds(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"--rounds={value} is invalid: must be >= 1")
    return value


def main(argv=None) -> int:
    p = OneLineParser(prog="python -m benchmarks.bench_main_job", description=__doc__.splitlines()[0])
    p.add_argument("--a", type=_checkout, required=True, help="checkout A (e.g. the base commit's worktree)")
    p.add_argument("--b", type=_checkout, required=True, help="checkout B (e.g. this one)")
    p.add_argument("--a-backend", choices=BACKENDS, default="", help="BARSWARM_BACKEND of A's runs (default: unset)")
    p.add_argument("--b-backend", choices=BACKENDS, default="", help="BARSWARM_BACKEND of B's runs (default: unset)")
    p.add_argument("--rounds", type=_rounds, default=3, help="interleaved runs of each (default: %(default)s)")
    p.add_argument("--args", default="", help="extra arguments of both checkouts' runs, one string")
    p.add_argument("--b-args", default="", help="extra arguments of B's runs only, one string (e.g. '--workers 1')")
    p.add_argument("--python", default=sys.executable, help="interpreter of both (default: this one)")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    backends = {"a": args.a_backend, "b": args.b_backend}
    try:
        both = shlex.split(args.args)
        extra = {"a": both, "b": [*both, *shlex.split(args.b_args)]}
        result = compare(args.a, args.b, args.rounds, backends, extra, args.python)
    except RuntimeError as exc:
        print(f"bench_main_job: error: {exc}", file=sys.stderr)
        return 2
    text = json.dumps(result, indent=2)
    print(text)
    print(
        f"main job b / a: wall {result['ratios']['b_over_a_wall']:.3f}, cpu {result['ratios']['b_over_a_cpu']:.3f}"
        f" (median of {args.rounds} rounds; target: wall <= 0.5)"
    )
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
