"""Adversarial drives that push bars into each other, and how deep they get.

Penetration is ``2 * bar_radius`` minus the exact segment distance of two bars
(``barswarm_env.geometry``), as a fraction of the thickness ``2 * bar_radius``;
1 means the bars' axes meet, which is where they cross. The drives:

* ``pair``: two bars (T-junction, side by side, diagonal, end to end, turning),
  both at full command into each other.
* ``crush``: ten bars all driven at full speed towards the origin, turning
  alternately left and right (a pile-up with many simultaneous contacts).
* ``unicycle_pair`` and ``unicycle_crush``: the same with the two-robot embodiment.
* ``crowd``: N bars at the paper's density (``sized_kwargs(N)``), every bar at full speed
  towards the swarm's centroid, alternate bars turning at +1 and -1 of ``max_turn_rate``:
  a crowd that compresses into a disc many layers deep.

``largest_accepted(**kw)`` raises every actuator (force and torque, bars and robots)
to the largest value the config accepts (forces to their bound, torques to the largest
float). ``tests/barswarm_env/test_physics_guarantees.py`` runs a few of these; this script sweeps
more seeds and prints JSON:

    python -m benchmarks.contact_drives --seeds 40 --crowd-sizes 100 300
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from barswarm_env import barswarm_v0, make_config
from barswarm_env.config import BarSwarmConfig
from barswarm_env.geometry import bar_distance
from barswarm_env.graph import complete_edges
from barswarm_env.sizing import sized_kwargs

from .report import emit_json, machine

#: name -> (poses (2, 3), body-frame actions (2, 3)) of two bars driven at each other.
PAIR_CASES = {
    "tee": ([[0.0, -0.6, 0.0], [0.0, 0.2, np.pi / 2]], [[0, 1, 0], [-1, 0, 0]]),
    "tee_turning": ([[0.0, -0.6, 0.0], [0.0, 0.2, np.pi / 2]], [[0, 1, 1], [-1, 0, -1]]),
    "side_by_side": ([[0.0, -0.3, 0.0], [0.3, 0.3, 0.0]], [[0, 1, 1], [0, -1, 1]]),
    "diagonal": ([[0.0, -0.4, 0.0], [0.3, 0.4, 0.3]], [[1, 1, 1], [-1, -1, -1]]),
    "end_to_end": ([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]], [[1, 0, 0], [-1, 0, 0]]),
}
#: The same for unicycles: actions (q_A, w_A, q_B, w_B); robots start facing across their bar.
UNICYCLE_PAIR_CASES = {
    "side_by_side": ([[0.0, -0.3, 0.0], [0.4, 0.3, 0.0]], [[1, 0, 1, 0], [-1, 0, -1, 0]]),
    "turning": ([[0.0, -0.3, 0.0], [0.4, 0.3, 0.0]], [[1, 1, 1, -1], [-1, -1, -1, 1]]),
    "tee": ([[0.0, -0.5, 0.0], [0.0, 0.2, np.pi / 2]], [[1, 0, 1, 0], [1, 1, 1, 1]]),
}


@dataclasses.dataclass
class Drive:
    """Outcome of one drive: deepest penetration (fraction of thickness) and what went wrong."""

    worst: float  # max over steps and pairs of (2 r - d) / (2 r)
    min_distance: float  # smallest segment distance seen (0: crossed)
    finite: bool  # every reward and body state finite
    worst_poses: np.ndarray  # (2, 3) body poses of the deepest pair at its worst step
    worst_half_lengths: np.ndarray  # (2,)


#: Torques have no upper bound (their push is capped by the force holding their pivot).
TORQUES = ("max_torque", "robot_max_torque")


def largest_accepted(**kwargs) -> dict:
    """``kwargs`` with every actuator bound raised to the largest value the config accepts.

    Forces go to the bound of ``actuator_push``; torques to the largest float.
    """
    out = dict(kwargs)
    for name in make_config(**kwargs).actuator_pushes():
        if name in TORQUES:  # first: a stronger force needs a stronger torque (torque_hold)
            out[name] = float(np.finfo(float).max)
    cfg = make_config(**out)
    for name, push in cfg.actuator_pushes().items():
        if name in TORQUES:
            continue
        value = getattr(cfg, name) * cfg.actuator_push / push
        while cfg.replace(**{name: value}).actuator_pushes()[name] > cfg.actuator_push:
            value = float(np.nextafter(value, 0.0))  # rounding put it over its bound
        out[name] = value
    make_config(**out)  # all together accepted
    return out


def drive(env, poses, policy, steps: int, physics_steps: bool = False, observe=None) -> Drive:
    """Reset ``env`` to ``poses``, apply ``policy(base_env)`` (an action array) for ``steps`` steps.

    Depth is read after every control step, or with ``physics_steps`` after every physics step
    (many substeps move a bar far within one control step); ``observe(state)``, if given, sees each.
    """
    base = env.unwrapped
    cfg = base.config
    h = cfg.half_lengths
    thickness = 2.0 * cfg.bar_radius
    env.reset(seed=0, options={"poses": np.asarray(poses, dtype=float)})
    pairs = complete_edges(cfg.n_bars)
    out = Drive(0.0, np.inf, True, np.zeros((2, 3)), h[:2].copy())
    samples = []
    if physics_steps:
        world, step = base._world, base._world.physics_step

        def sampled(dt: float) -> None:
            step(dt)
            samples.append(world.state())

        world.physics_step = sampled
    for _ in range(steps):
        _, reward, _, _ = base.step_array(policy(base))
        out.finite &= bool(np.isfinite(reward).all())
        states, samples[:] = (samples[:] or [base._world.state()]), []
        for state in states:
            _record(out, state, pairs, h, thickness)
            if observe is not None:
                observe(state)
    return out


def _record(out: Drive, state: np.ndarray, pairs: np.ndarray, h: np.ndarray, thickness: float) -> None:
    """Update ``out`` with the depth of every pair of bars in ``state``."""
    d = bar_distance(state[pairs[:, 0], :3], state[pairs[:, 1], :3], h[pairs[:, 0]], h[pairs[:, 1]])
    out.finite &= bool(np.isfinite(state).all())
    out.min_distance = min(out.min_distance, float(d.min()))
    k = int(np.argmin(d))
    if (thickness - d[k]) / thickness > out.worst:
        out.worst = float((thickness - d[k]) / thickness)
        out.worst_poses = state[pairs[k], :3].copy()
        out.worst_half_lengths = h[pairs[k]].copy()


def pair(case: str, steps: int = 150, unicycle: bool = False, **kwargs) -> Drive:
    """Two bars (or two robot-carried bars) driven at each other at full command."""
    cases = UNICYCLE_PAIR_CASES if unicycle else PAIR_CASES
    poses, actions = cases[case]
    if unicycle:
        kwargs["embodiment"] = "unicycle"
    env = barswarm_v0.parallel_env(n_bars=2, **kwargs)
    act = np.asarray(actions, dtype=float)
    return drive(env, poses, lambda base: act, steps)


def crush_bars(base) -> np.ndarray:
    """Every bar at full speed towards the origin (in its own frame), turning alternately."""
    state = base._world.state()
    n = len(state)
    to_origin = -state[:, :2] / (np.linalg.norm(state[:, :2], axis=1, keepdims=True) + 1e-12)
    cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
    forward = cos * to_origin[:, 0] + sin * to_origin[:, 1]
    side = cos * to_origin[:, 1] - sin * to_origin[:, 0]
    return np.column_stack((forward, side, 0.5 * (-1.0) ** np.arange(n)))


def crush_unicycles(base) -> np.ndarray:
    """Every robot at full speed, steering towards the origin."""
    robots = base._world.robot_state()
    heading_error = np.angle(np.exp(1j * (np.arctan2(-robots[:, 1], -robots[:, 0]) - robots[:, 2])))
    turn = np.clip(heading_error, -1.0, 1.0)
    return np.column_stack((np.ones(len(robots)), turn)).reshape(-1, 4)


def crush(seed: int, steps: int = 250, unicycle: bool = False, n_bars: int = 10, physics_steps: bool = False,
          **kwargs) -> Drive:
    """``n_bars`` bars from the seeded default spawn, all driven into a pile at the origin."""
    if unicycle:
        kwargs["embodiment"] = "unicycle"
    env = barswarm_v0.parallel_env(n_bars=n_bars, **kwargs)
    env.reset(seed=seed)
    return drive(env, env.unwrapped.poses, crush_unicycles if unicycle else crush_bars, steps, physics_steps)


def crowd_bars(base) -> np.ndarray:
    """Every bar at full speed towards the swarm's centroid (in its own frame), turning at +1 and -1."""
    state = base._world.state()
    to_centre = state[:, :2].mean(axis=0) - state[:, :2]
    to_centre /= np.linalg.norm(to_centre, axis=1, keepdims=True) + 1e-12
    cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
    forward = cos * to_centre[:, 0] + sin * to_centre[:, 1]
    side = cos * to_centre[:, 1] - sin * to_centre[:, 0]
    return np.column_stack((forward, side, (-1.0) ** np.arange(len(state))))


def crowd(n_bars: int, seed: int, steps: int = 400, physics_steps: bool = False, **kwargs) -> Drive:
    """``n_bars`` bars from the seeded spawn of ``sized_kwargs(n_bars)``, pressed into a crowd at their centroid."""
    env = barswarm_v0.parallel_env(**{**sized_kwargs(n_bars), **kwargs})
    env.reset(seed=seed)
    return drive(env, env.unwrapped.poses, crowd_bars, steps, physics_steps)


@dataclasses.dataclass
class TrunkDrive:
    """Outcome of a trunk pile-up: bars and trunks, as fractions of the bar's thickness."""

    bars: Drive  # bar-bar contacts, as in ``drive``
    worst_sink: float  # max of (bar_radius + trunk_radius - d) / (2 bar_radius), d: trunk centre to bar axis
    min_centre_distance: float  # smallest distance from a trunk's centre to a bar's axis (0: crossed)


def trunk_pile(seed: int, steps: int = 150, **kwargs) -> TrunkDrive:
    """Ten bars of the seeded ``orchard`` spawn, all at full speed onto the trunk nearest their centroid.

    Bars and trunks are read after every physics step.
    """
    env = barswarm_v0.parallel_env(scenario="orchard", **kwargs)
    base = env.unwrapped
    env.reset(seed=seed)
    poses = base.poses
    env.reset(seed=0, options={"poses": poses})  # the trunks ``drive`` will plant (its reset uses seed 0)
    cfg = base.config
    trunks = np.array([tuple(shape.offset) for shape in base._world._shape_static])
    target = trunks[np.argmin(np.linalg.norm(trunks - poses[:, :2].mean(axis=0), axis=1))]
    h = cfg.half_lengths[:, None]
    least = [np.inf]

    def axis_distance(state) -> None:  # the distance from every trunk centre to every bar's axis
        u = np.column_stack((np.cos(state[:, 2]), np.sin(state[:, 2])))[:, None, :]
        rel = trunks[None, :, :] - state[:, None, :2]
        along = (rel * u).sum(axis=2)
        nearest = rel - np.clip(along, -h, h)[..., None] * u
        least[0] = min(least[0], float(np.linalg.norm(nearest, axis=2).min()))

    def onto_trunk(b):
        state = b._world.state()
        to = target - state[:, :2]
        to /= np.linalg.norm(to, axis=1, keepdims=True) + 1e-12
        cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
        return np.column_stack((cos * to[:, 0] + sin * to[:, 1], cos * to[:, 1] - sin * to[:, 0],
                                (-1.0) ** np.arange(len(state))))

    bars = drive(env, poses, onto_trunk, steps, physics_steps=True, observe=axis_distance)
    sink = (cfg.bar_radius + cfg.trunk_radius - least[0]) / (2.0 * cfg.bar_radius)
    return TrunkDrive(bars, sink, least[0])


def fastest(embodiment: str = "bar") -> dict:
    """Top accepted speed: a bar point (a robot) travels max_step_travel of its radius per physics step,
    or a bar's midpoint max_step_translation of it, whichever binds first."""
    return fastest_at(make_config(embodiment=embodiment))


def fastest_at(cfg: BarSwarmConfig) -> dict:
    """``fastest`` for the dt and substeps of ``cfg``."""
    embodiment = cfg.embodiment
    limit = cfg.max_step_travel / cfg.physics_dt * (1 - 1e-9)
    if embodiment == "unicycle":
        return {"embodiment": embodiment,
                "robot_max_speed": limit * cfg.robot_radius - cfg.robot_max_turn_rate * cfg.control_offset}
    travel = (limit * cfg.bar_radius - cfg.max_turn_rate * cfg.half_length) / np.sqrt(2)
    translation = cfg.max_step_translation * cfg.bar_radius / (np.sqrt(2) * cfg.physics_dt) * (1 - 1e-9)
    return {"max_speed": min(travel, translation)}


def fast_accepted(substeps: int) -> dict:
    """Bars at ``substeps``: top speed (``fastest``), the largest force and the weakest torque the config accepts."""
    cfg = make_config(substeps=substeps)
    out = {"substeps": substeps, **fastest_at(cfg)}
    out["max_force"] = largest_accepted(**out)["max_force"]  # (with the largest torque)
    out["max_torque"] = cfg.torque_hold * out["max_force"] * float(np.max(cfg.half_lengths)) * (1 + 1e-9)
    make_config(**out)
    return out


def settings(embodiment: str = "bar") -> dict[str, dict]:
    """Named configs of the sweep: defaults, strongest actuators, fastest bars at the strongest actuators."""
    base = {"embodiment": embodiment} if embodiment == "unicycle" else {}
    return {
        "default": base,
        "largest_actuators": largest_accepted(**base),
        "largest_actuators_fastest": largest_accepted(**fastest(embodiment)),
    }



def penetration_row(setting: str, embodiment: str, runs) -> dict:
    """The JSON row of one setting: its drives' worst, 90th-percentile and median penetration, least distance."""
    worst = np.array([r.worst for r in runs])
    return {
        "setting": setting,
        "embodiment": embodiment,
        "drives": len(runs),
        "max_penetration": float(worst.max()),
        "p90_penetration": float(np.percentile(worst, 90)),
        "median_penetration": float(np.median(worst)),
        "min_distance": float(min(r.min_distance for r in runs)),
        "all_finite": all(r.finite for r in runs),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=40, help="crush seeds per setting (default 40)")
    p.add_argument("--crowd-sizes", type=int, nargs="*", default=[100, 300], help="crowd drives: swarm sizes")
    p.add_argument("--crowd-seeds", type=int, default=2, help="crowd drives: spawns per size (default 2)")
    p.add_argument("--out", default=None, help="also write the JSON here")
    args = p.parse_args(argv)
    if args.seeds < 1:
        print(f"error: --seeds {args.seeds} is invalid: must be >= 1", file=sys.stderr)
        return 2
    if args.crowd_seeds < 1 or any(n < 2 for n in args.crowd_sizes):
        print(f"error: --crowd-sizes {args.crowd_sizes} --crowd-seeds {args.crowd_seeds} are invalid: sizes must be "
              ">= 2 and seeds >= 1", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rows = []
    for embodiment in ("bar", "unicycle"):
        unicycle = embodiment == "unicycle"
        for name, kw in settings(embodiment).items():
            kw = {k: v for k, v in kw.items() if k != "embodiment"}
            cases = UNICYCLE_PAIR_CASES if unicycle else PAIR_CASES
            runs = [pair(c, unicycle=unicycle, **kw) for c in cases]
            runs += [crush(s, unicycle=unicycle, **kw) for s in range(args.seeds)]
            rows.append(penetration_row(name, "unicycle" if unicycle else "bar", runs))
            print(f"{name:32s} {rows[-1]['embodiment']:8s} max {rows[-1]['max_penetration']:.3f} p90 "
                  f"{rows[-1]['p90_penetration']:.3f} min d {rows[-1]['min_distance']:.4f}", flush=True)
    for n in args.crowd_sizes:
        runs = [crowd(n, seed) for seed in range(args.crowd_seeds)]
        rows.append(penetration_row(f"crowd N={n}", "bar", runs))
        print(f"{rows[-1]['setting']:32s} bar      max {rows[-1]['max_penetration']:.3f} "
              f"min d {rows[-1]['min_distance']:.4f}", flush=True)
    emit_json({"machine": machine(), "seconds": time.perf_counter() - t0, "rows": rows}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
