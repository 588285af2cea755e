"""Throughput of barswarm_v0 against its own physics floor and against mpe2's simple_spread.

For every N, topology, embodiment and action source it rolls the policy out to
record its actions (policy time reported separately), replays them timing
``env.step`` alone (process CPU time: ``CLOCK``), then replays the very same world commands on a bare
world of the same embodiment from the same start (same bodies, joints, static bodies, substeps and
contact callbacks), reading the bars' state back after each step as the env must (one batched pymunk
read; nothing else): the physics floor (``floor_us``; ``advance_floor_us`` is the same replay without
the read).
At constant density (spawn square side 6 m * sqrt(N / 10), the paper's density).
The orchard rows (``--orchard-sizes``, default N = 10 and 100, bar embodiment, both
topologies) run the same measurement on ``orchard_aggregate`` with 11 rows x 20 trees
(220 trunks), each in the same alternated rounds as a plain row of the same N and topology
(random actions; ``plain_step_us`` in the row): the ratios give their step time over that
plain row's (target <= 1.3), which a changing machine load disturbs little. Every row also
replays the same actions through ``step_array`` (``step_array_us``): ``dict_over_array`` is
the dict API's cost over the array API's (``n10_<topology>_dict_over_array_step``).
The numpy rows (``--numpy-sizes``, default N = 10; complete graph, random actions) run the
same measurement with ``BARSWARM_BACKEND=numpy`` (what an install without numba runs). The numpy
path's cost, ``n<N>_complete_numpy_over_compiled_step``, is not the ratio of those rows (measured
minutes apart, it carries the machine's load changes between them): it is the median of per-round
ratios of ``benchmarks.bench_step_ab``'s bursts of ``step_array`` in two fresh processes of this
checkout, one on each backend, interleaved (``--numpy-rounds`` rounds; ``numpy_over_compiled`` in the JSON).
The expert rows (``--expert-sizes``,
default N = 10 and 100) are ``benchmarks.bench_expert``'s (``sized_kwargs(N)``: complete
graph, N - 1 slots; CPU time of the expert's call over the env step's; the median of three runs).
Every row alternates ``--rounds`` replays of the env (``step``, then ``step_array``) and of its floor
and keeps the fastest of each, so that a busy machine disturbs the ratios less. The ratios of those
fastest replays (``step_over_floor``, the orchard's ``..._step_over_plain``) can still fall on different
moments of the machine for the two sides; beside each, the run also gives a load-robust one: the median over
rounds of the per-round ratio, both sides measured back to back in the same round (the row's
``step_over_floor_median`` and ``step_over_plain_median``; ``ratios`` keys ending in ``_median``:
``n10_<topology>_step_over_floor_median``, ``orchard_n<N>_<topology>_random_step_over_plain_median``), as the
numpy / compiled ratio is. ``targets`` in the JSON lists issue 25's ratios this run measured (the fastest
replays' ratios), each with its bound and whether it is met.

    python -m benchmarks.bench_step                 # full table, JSON to stdout's end
    python -m benchmarks.bench_step --quick --out bench.json

Prints a readable table, then the JSON (also written to --out). Never asserts. The mpe2
reference is the newest ``simple_spread`` the installed mpe2 has (``simple_spread_v4``
since mpe2 1.2, ``simple_spread_v3`` before); without one, ``"mpe2_simple_spread"`` is
``{"error": ...}`` and the table says so.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import pathlib
import statistics
import sys
import time

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.physics import make_world
from barswarm_env.snapshot import backend_name as active_backend
from baselines.policies import make_policy

from . import bench_step_ab
from .action_plan import record_plan
from .bench_expert import backend, bench_size
from .report import emit_json, machine

#: mpe2's names of the simple_spread reference, newest first (mpe2 1.2 renamed simple_spread_v3 to v4).
SIMPLE_SPREAD_VERSIONS = ("simple_spread_v4", "simple_spread_v3")
FULL_SIZES = (3, 10, 30, 100, 300, 1000)
QUICK_SIZES = (3, 10)
PAPER_SPAWN, PAPER_N = 6.0, 10
#: The orchard rows: sizes, and rows x trees of the orchard (220 trunks).
ORCHARD_SIZES = (10, 100)
ORCHARD = {"scenario": "orchard_aggregate", "orchard_rows": 11, "trees_per_row": 20}
#: The clock of barswarm's rows: this process's CPU time, so that other programs on a busy machine do not
#: enter the ratios (the env and pymunk are single-threaded); mpe2's reference is timed by the wall clock.
CLOCK = time.process_time
#: Alternated replays of the env and of the floor per row, the fastest of each kept (``--rounds``).
ROUNDS = 5
#: The parts ``Case.replay`` times every round: ``env.step``, ``step_array``, the floor, the floor without its read.
REPLAYS = ("env", "array", "floor", "advance_floor")
#: Sizes of the numpy-backend rows and of the expert rows (``--numpy-sizes``, ``--expert-sizes``).
NUMPY_SIZES, EXPERT_SIZES = (10,), (10, 100)
#: Interleaved rounds of the numpy path against the compiled one (``--numpy-rounds``; ``bench_step_ab``'s bursts).
NUMPY_ROUNDS = 20
#: The checkout this script belongs to: both processes of the numpy / compiled comparison run its code.
CHECKOUT = pathlib.Path(__file__).resolve().parents[1]
#: "The dict API's overhead over step_array measured and kept small": the bound this script holds it to.
DICT_BOUND = 1.25
#: Issue 25's bounds on this script's ratios: (what, key in ``ratios``, bound); the orchard's bound applies
#: to every ``orchard_..._step_over_plain`` key. The issue gives the dict API's no number: ``DICT_BOUND`` is ours.
TARGETS = (
    ("env step / physics floor, N = 10 complete, random", "n10_complete_step_over_floor", 2.0),
    ("env step / physics floor, N = 10 proximity, random", "n10_proximity_step_over_floor", 2.5),
    ("numpy path / compiled path, env step N = 10", "n10_complete_numpy_over_compiled_step", 3.0),
    ("dict step / step_array, N = 10 complete", "n10_complete_dict_over_array_step", DICT_BOUND),
    ("dict step / step_array, N = 10 proximity", "n10_proximity_dict_over_array_step", DICT_BOUND),
    ("expert policy / env step, N = 10 complete", "expert_over_step_n10_complete", 1.0),
    ("expert policy / env step, N = 100 complete (99 slots)", "expert_over_step_n100_complete", 0.5),
)
ORCHARD_BOUND = 1.3


def spawn_size(n: int) -> float:
    return PAPER_SPAWN * math.sqrt(n / PAPER_N)


def bench_env(
    n, topology, embodiment, actions, budget, min_steps, warmup=5, scenario="random", backend_name=None, rounds=ROUNDS
):
    """Time env.step for one configuration; actions are generated first, then replayed in the timed loop.

    The replay of ``env.step``, of ``step_array`` on the same actions and the floor's replay alternate
    ``rounds`` times; each keeps its fastest replay (a busy machine only ever adds time), and the ratios
    are of those.

    Generating them in the timed loop would charge the env with the policy's cache
    pollution: interleaving the numpy-heavy expert slows env.step (docs/results/2026-12-20-performance.md).
    ``scenario="orchard_aggregate"`` is the orchard of ``ORCHARD`` (its own spawn area);
    ``backend_name="numpy"`` runs the env (and the expert) on the numpy path.
    """
    if backend_name is not None:
        with backend(backend_name):
            return bench_env(n, topology, embodiment, actions, budget, min_steps, warmup, scenario, None, rounds)
    case = Case(n, topology, embodiment, actions, budget, min_steps, warmup, scenario)
    measure([case], rounds)
    return case.row()


def bench_orchard_pair(n, topology, budget, min_steps, rounds=ROUNDS) -> dict:
    """The orchard row at N bars, measured in the same alternated rounds as a plain row of the same N and
    topology (random actions): its ``plain_step_us`` is that row's step, so that their ratio does not carry
    the machine's changes between two rows measured minutes apart."""
    plain = Case(n, topology, "bar", "random", budget, min_steps, scenario="random")
    orchard = Case(n, topology, "bar", "random", budget, min_steps, scenario=ORCHARD["scenario"])
    measure([plain, orchard], rounds)
    return orchard_row(plain, orchard)


def orchard_row(plain: Case, orchard: Case) -> dict:
    """The orchard case's row with the plain case's step and floor, both measured in the same rounds, and the
    median over those rounds of the orchard's ``env.step`` replay over the plain one's (``step_over_plain_median``)."""
    row, paired = orchard.row(), plain.row()
    row["plain_step_us"], row["plain_floor_us"] = paired["step_us"], paired["floor_us"]
    row["step_over_plain_median"] = median_ratio(orchard.times["env"], plain.times["env"])
    return row


def median_ratio(numerators, denominators) -> float:
    """The median over rounds of the per-round ratio ``numerators[i] / denominators[i]`` (one time per round each)."""
    if len(numerators) != len(denominators) or not numerators:
        raise ValueError(f"per-round times of {len(numerators)} and {len(denominators)} rounds: need as many, >= 1")
    return statistics.median(a / b for a, b in zip(numerators, denominators))


class Case:
    """One configuration's env, its recorded plan (dicts and the same actions as arrays) and world commands,
    and the seconds of every round's replay of ``env.step``, ``step_array`` and the physics floor (``times``,
    one entry per ``replay``; ``measure``); the fastest of each is the row's."""

    def __init__(self, n, topology, embodiment, actions, budget, min_steps, warmup=5, scenario="random"):
        self.path = active_backend()  # what the env built below runs on
        kwargs = dict(n_bars=n, topology=topology, max_cycles=10**9)
        if scenario == "random":
            kwargs["spawn_size"] = spawn_size(n)
        else:
            kwargs.update({**ORCHARD, "scenario": scenario})
        if embodiment != "bar":
            kwargs["embodiment"] = embodiment
        self.env = env = barswarm_v0.parallel_env(**kwargs)
        self.base = base = env.unwrapped
        policy = make_policy("expert" if actions == "expert" else "random", env, seed=0)

        def more(k: int, policy_time: float) -> bool:
            return policy_time < budget and k < 100 * min_steps or k < min_steps

        self.plan, self.policy_time = record_plan(env, policy, more, CLOCK, warmup)
        self.arrays = [np.stack([act[a] for a in base.possible_agents]) for act in self.plan]
        self.start_poses = np.column_stack((base.poses[:, :2], base.body_angles))
        self.statics = base.scenario.statics  # the episode's static bodies (seed 0), which the floor's world adds too
        self.commands = []  # the episode once, untimed, for the world commands the floor replays
        for act in self.plan:
            env.step(act)
            self.commands.append(base._world.command_buffer.copy())
        self.key = (n, scenario, topology, embodiment, actions)
        self.times = {part: [] for part in REPLAYS}

    def replay(self) -> None:
        """One round: ``env.step`` over the plan, ``step_array`` over the same actions, then the floor (with the
        state read, then without it)."""
        env, base = self.env, self.base
        times = self.times
        env.reset(seed=0)
        t0 = CLOCK()
        for act in self.plan:
            env.step(act)
        times["env"].append(CLOCK() - t0)
        env.reset(seed=0)
        t0 = CLOCK()
        for act in self.arrays:
            base.step_array(act)
        times["array"].append(CLOCK() - t0)
        replay = (base.config, self.start_poses, self.commands)
        times["floor"].append(floor_time(*replay, statics=self.statics))
        times["advance_floor"].append(floor_time(*replay, read=False, statics=self.statics))

    def row(self) -> dict:
        """The row of the rounds replayed so far (at least one): the fastest replay of each part, their ratios, and
        the median over rounds of the per-round step / floor ratio (``step_over_floor_median``)."""
        n, scenario, topology, embodiment, actions = self.key
        steps, base, times = len(self.commands), self.base, self.times
        env_time, array_time, floor, advance_floor = (min(times[part]) for part in REPLAYS)
        self.env.close()
        return {
            "n_bars": n,
            "scenario": scenario,
            "backend": self.path,
            "trunks": len(base.scenario.statics) if scenario != "random" else 0,
            "topology": topology,
            "embodiment": embodiment,
            "actions": actions,
            "steps": steps,
            "step_us": 1e6 * env_time / steps,
            "step_array_us": 1e6 * array_time / steps,
            "policy_us": 1e6 * self.policy_time / steps,
            "floor_us": 1e6 * floor / steps,
            "advance_floor_us": 1e6 * advance_floor / steps,
            "env_steps_per_s": steps / env_time,
            "agent_steps_per_s": n * steps / env_time,
            "step_over_floor": env_time / floor,
            "step_over_floor_median": median_ratio(times["env"], times["floor"]),
            "dict_over_array": env_time / array_time,
            "rounds": len(times["env"]),
        }


def measure(cases, rounds: int) -> None:
    """Alternate ``rounds`` replays of every case (so that a change of the machine's load hits them all)."""
    for _ in range(rounds):
        for case in cases:
            case.replay()


def floor_time(config, poses, commands, read: bool = True, statics=None) -> float:
    """Seconds to replay ``commands`` on a bare world from the same start: the physics floor.

    Each control step is what the env cannot do without: write the commands and run the substeps
    (``World.advance``), then read the bars' state back (``World.state``, one batched pymunk read: a step
    observes the state it made). ``read=False`` leaves the read out (``advance_floor_us``, the floor's
    definition before the sixth pass). ``statics``: the scenario's static bodies (the orchard's trunks), added
    as the env adds them."""
    world = make_world(config)
    if statics is not None and len(statics):
        world.add_static_bodies(statics)
    world.set_poses(poses)
    buffer, advance, state = world.command_buffer, world.advance, world.state
    t0 = CLOCK()
    for cmd in commands:
        buffer[:] = cmd
        advance()
        if read:
            state()
    return CLOCK() - t0


def numpy_over_compiled(n: int, rounds: int) -> dict:
    """The numpy path's ``step_array`` against the compiled one's at N bars (complete graph, random actions):
    ``bench_step_ab``'s interleaved bursts in two fresh processes of this checkout, one per backend; the row's
    ``median_ratio_numpy_over_compiled`` is the median of the per-round ratios, which the machine's load moves
    little (both sides see the same moments)."""
    dirs = {"compiled": str(CHECKOUT), "numpy": str(CHECKOUT)}
    with contextlib.redirect_stdout(sys.stderr):  # its progress lines, not this script's JSON
        (row,) = bench_step_ab.compare(
            dirs, rounds, [("bar", "complete", n)], backend={"compiled": "numba", "numpy": "numpy"}
        )
    return row


def load_simple_spread():
    """(name, module) of the newest simple_spread of the installed mpe2; ImportError naming every name tried."""
    failures = []
    for name in SIMPLE_SPREAD_VERSIONS:
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ImportError as exc:
            failures.append(f"mpe2.{name}: {exc}")
    raise ImportError("; ".join(failures))


def bench_mpe2(n=10, steps=300) -> dict:
    """agent-steps/s of mpe2's simple_spread (N agents, continuous actions), or ``{"error": ...}`` without it."""
    try:
        name, module = load_simple_spread()
    except ImportError as exc:
        return {"error": f'no mpe2 simple_spread reference ({exc}); install it with pip install -e ".[bench]"'}
    env = module.parallel_env(N=n, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=0)
    actions = [{a: env.action_space(a).sample() for a in env.agents} for _ in range(steps)]
    t0 = time.perf_counter()
    for act in actions:
        env.step(act)
    dt = time.perf_counter() - t0
    return {
        "env": name,
        "mpe2_version": package_version("mpe2"),
        "n_agents": n,
        "step_us": 1e6 * dt / steps,
        "agent_steps_per_s": n * steps / dt,
    }


def package_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def mpe2_line(mpe: dict) -> str:
    """The table's line about the mpe2 reference: its speed, or why there is none."""
    if "error" in mpe:
        return f"mpe2 reference: error: {mpe['error']}"
    return f"mpe2 {mpe['env']} N={mpe['n_agents']} continuous: {mpe['agent_steps_per_s']:,.0f} agent-steps/s"


def ratios(rows, mpe, numpy_pairs=()):
    """Every ratio of the run; ``numpy_pairs`` are ``numpy_over_compiled``'s rows."""
    compiled = "numba" if any(r["backend"] == "numba" for r in rows) else "numpy"

    def find(n, topology="complete", actions="random", scenario="random", path=compiled):
        for r in rows:
            key = (r["n_bars"], r["topology"], r["embodiment"], r["actions"], r["scenario"], r["backend"])
            if key == (n, topology, "bar", actions, scenario, path):
                return r
        return None

    out = {}
    r10 = find(10)
    if r10:
        out["n10_complete_step_over_floor"] = r10["step_over_floor"]
        out["n10_complete_step_over_floor_median"] = r10["step_over_floor_median"]
        if "agent_steps_per_s" in mpe:
            out["n10_agent_steps_over_mpe2"] = r10["agent_steps_per_s"] / mpe["agent_steps_per_s"]
    p10 = find(10, "proximity")
    if p10:
        out["n10_proximity_step_over_floor"] = p10["step_over_floor"]
        out["n10_proximity_step_over_floor_median"] = p10["step_over_floor_median"]
    for r in numpy_pairs:  # the interleaved comparison of the two backends (not the rows, minutes apart)
        out[f"n{r['n_bars']}_{r['topology']}_numpy_over_compiled_step"] = r["median_ratio_numpy_over_compiled"]
    p100, p1000 = find(100, "proximity"), find(1000, "proximity")
    if p100 and p1000:
        out["proximity_n1000_over_n100_step_time"] = p1000["step_us"] / p100["step_us"]
    c1000 = find(1000)
    if c1000:
        out["complete_n1000_step_ms"] = c1000["step_us"] / 1000
    for r in rows:  # the orchard over the plain row measured in the same rounds
        if r["scenario"] != "random" and r["embodiment"] == "bar" and "plain_step_us" in r:
            key = f"orchard_n{r['n_bars']}_{r['topology']}_{r['actions']}_step_over_plain"
            out[key] = r["step_us"] / r["plain_step_us"]
            out[f"{key}_median"] = r["step_over_plain_median"]  # the same rounds' ratios, their median
    for r in rows:  # the dict API over step_array: same actions, same rounds
        if r is find(r["n_bars"], r["topology"]):
            out[f"n{r['n_bars']}_{r['topology']}_dict_over_array_step"] = r["dict_over_array"]
    return out


def expert_ratios(expert_rows) -> dict:
    """``expert_over_step_n<N>_complete``: the expert's CPU time over the env step's (``bench_expert`` rows)."""
    return {f"expert_over_step_n{r['n_bars']}_complete": r["policy_over_step"] for r in expert_rows}


def targets(ratios_: dict) -> list[dict]:
    """Issue 25's targets this run measured: each ratio with its bound and whether it is met."""
    found = [(name, key, bound) for name, key, bound in TARGETS if key in ratios_]
    found += [
        (f"orchard step / plain step, {key.split('_')[1][1:]} bars, {key.split('_')[2]}", key, ORCHARD_BOUND)
        for key in ratios_
        if key.startswith("orchard_") and key.endswith("_random_step_over_plain")
    ]
    return [{"ratio": name, "key": key, "value": ratios_[key], "target": bound, "met": ratios_[key] <= bound}
            for name, key, bound in found]  # fmt: skip


#: Short names of the scenarios in the table.
SCENARIO_LABEL = {"random": "plain", "orchard_aggregate": "orchard"}


def format_table(rows) -> str:
    """One line per row; ``x floor`` and ``x plain`` (orchard rows) are the fastest replays' ratios, ``med`` the
    median over rounds of the per-round ratio."""
    head = f"{'N':>5} {'scenario':>9} {'topology':>9} {'embod.':>8} {'actions':>7} {'path':>6} {'step us':>9} "
    head += f"{'floor us':>9} "
    head += f"{'x floor':>8} {'med':>5} {'x plain':>8} {'med':>5} {'agent-steps/s':>14} {'policy us':>10}"
    lines = [head]
    for r in rows:
        plain = f"{'':>8} {'':>5}"  # only the orchard rows have a plain row measured in their rounds
        if "plain_step_us" in r:
            plain = f"{r['step_us'] / r['plain_step_us']:>8.2f} {r['step_over_plain_median']:>5.2f}"
        lines.append(
            f"{r['n_bars']:>5} {SCENARIO_LABEL.get(r['scenario'], r['scenario']):>9} {r['topology']:>9} "
            f"{r['embodiment']:>8} {r['actions']:>7} {r['backend']:>6} {r['step_us']:>9.1f} "
            f"{r['floor_us']:>9.1f} {r['step_over_floor']:>8.2f} {r['step_over_floor_median']:>5.2f} {plain} "
            f"{r['agent_steps_per_s']:>14,.0f} {r['policy_us']:>10.1f}"
        )
    return "\n".join(lines)


def size_list(text: str | None, default: tuple, option: str) -> tuple:
    """The sizes of a comma-separated option (empty: none), or ``default``; ValueError naming the option."""
    if text is None:
        return tuple(default)
    parts = [s.strip() for s in text.split(",") if s.strip()]
    if not all(s.isdigit() and int(s) >= 2 for s in parts):
        raise ValueError(f"{option} {text!r} is invalid: need comma-separated N >= 2 (or empty for none)")
    return tuple(int(s) for s in parts)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny sizes and budgets (for tests)")
    p.add_argument("--sizes", default=None, help="comma-separated N (default: 3,10,30,100,300,1000)")
    p.add_argument("--budget", type=float, default=1.0, help="seconds of env.step timing per row")
    p.add_argument("--embodiments", default="bar,unicycle", help="comma-separated embodiments")
    p.add_argument(
        "--orchard-sizes",
        default=None,
        help="comma-separated N of the orchard rows (bar embodiment; empty: none; default: 10,100, with --quick: 3)",
    )
    p.add_argument(
        "--numpy-sizes", default=None,
        help="comma-separated N of the numpy rows (complete, random actions; empty: none; default: 10, quick: 3)",
    )
    p.add_argument(
        "--numpy-rounds", type=int, default=NUMPY_ROUNDS,
        help=f"interleaved rounds of the numpy path against the compiled one (default {NUMPY_ROUNDS}, quick: 2)",
    )
    p.add_argument(
        "--expert-sizes", default=None,
        help="comma-separated N of the expert / step rows (sized_kwargs(N); empty: none; default: 10,100, quick: 3)",
    )
    p.add_argument("--expert-steps", type=int, default=100, help="timed steps per expert row (default 100)")
    p.add_argument("--rounds", type=int, default=ROUNDS, help=f"alternated replays per row (default {ROUNDS})")
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    try:
        numpy_sizes = size_list(args.numpy_sizes, QUICK_SIZES[:1] if args.quick else NUMPY_SIZES, "--numpy-sizes")
        expert_sizes = size_list(args.expert_sizes, QUICK_SIZES[:1] if args.quick else EXPERT_SIZES, "--expert-sizes")
        if args.expert_steps < 1 or args.rounds < 1 or args.numpy_rounds < 1:
            raise ValueError(
                f"--expert-steps {args.expert_steps} / --rounds {args.rounds} / --numpy-rounds {args.numpy_rounds} "
                "are invalid: need >= 1"
            )
    except ValueError as exc:
        print(f"bench_step: error: {exc}", file=sys.stderr)
        return 2
    sizes = QUICK_SIZES if args.quick else FULL_SIZES
    if args.sizes:
        sizes = tuple(int(s) for s in args.sizes.split(","))
    budget, min_steps = (0.05, 5) if args.quick else (args.budget, 20)
    rounds = 1 if args.quick else args.rounds
    rows = []
    for embodiment in args.embodiments.split(","):
        for topology in ("complete", "proximity"):
            for actions in ("random", "expert"):
                for n in sizes:
                    rows.append(bench_env(n, topology, embodiment, actions, budget, min_steps, rounds=rounds))
                    print(format_table(rows[-1:]).splitlines()[1], file=sys.stderr, flush=True)
    if args.orchard_sizes is None:
        orchard_sizes = QUICK_SIZES[:1] if args.quick else ORCHARD_SIZES
    else:
        orchard_sizes = [int(s) for s in args.orchard_sizes.split(",") if s.strip()]
    for topology in ("complete", "proximity"):
        for n in orchard_sizes:  # each with the plain row of the same N measured in the same rounds
            rows.append(bench_orchard_pair(n, topology, budget, min_steps, rounds=rounds))
            print(format_table(rows[-1:]).splitlines()[1], file=sys.stderr, flush=True)
    numpy_pairs = []
    for n in numpy_sizes:  # the numpy path (an install without numba), complete graph, random actions
        if active_backend() == "numpy":
            break  # every row above already ran on it
        rows.append(bench_env(n, "complete", "bar", "random", budget, min_steps, backend_name="numpy", rounds=rounds))
        print(format_table(rows[-1:]).splitlines()[1], file=sys.stderr, flush=True)
        numpy_pairs.append(numpy_over_compiled(n, 2 if args.quick else args.numpy_rounds))
    expert_rows = []
    for n in expert_sizes:  # bench_expert's rows: the expert's CPU time over the step's, sized_kwargs(n)
        trials = [bench_size(n, 10 if args.quick else args.expert_steps, backend_name=active_backend())
                  for _ in range(rounds if rounds < 3 else 3)]  # fmt: skip
        r = sorted(trials, key=lambda t: t["policy_over_step"])[len(trials) // 2]  # the median of (up to) 3 runs
        expert_rows.append(r)
        print(f"expert N={n} slots={r['slots']}: policy {r['policy_us']:.1f} us, step {r['step_us']:.1f} us, "
              f"policy/step {r['policy_over_step']:.2f}", file=sys.stderr, flush=True)  # fmt: skip
    mpe = bench_mpe2(steps=20 if args.quick else 300)
    all_ratios = {**ratios(rows, mpe, numpy_pairs), **expert_ratios(expert_rows)}
    result = {
        "machine": machine(),
        "rows": rows,
        "numpy_over_compiled": numpy_pairs,
        "expert_rows": expert_rows,
        "mpe2_simple_spread": mpe,
        "ratios": all_ratios,
        "targets": targets(all_ratios),
    }
    print(format_table(rows))
    print(mpe2_line(mpe))
    for key, value in result["ratios"].items():
        print(f"{key}: {value:.2f}")
    for t in result["targets"]:
        print(f"target: {t['ratio']}: {t['value']:.2f} (<= {t['target']}): {'met' if t['met'] else 'NOT met'}")
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
