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
float). ``tests/test_physics_guarantees.py`` runs a few of these; this script sweeps more seeds and prints JSON:

    python -m benchmarks.contact_drives --seeds 40 --crowd-sizes 100 300
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from barswarm_env import barswarm_v0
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
    cfg = BarSwarmConfig(**kwargs)
    out = dict(kwargs)
    for name, push in cfg.actuator_pushes().items():
        if name in TORQUES:
            out[name] = float(np.finfo(float).max)
            continue
        value = getattr(cfg, name) * cfg.actuator_push / push
        while dataclasses.replace(cfg, **{name: value}).actuator_pushes()[name] > cfg.actuator_push:
            value = float(np.nextafter(value, 0.0))  # rounding put it over its bound
        out[name] = value
    BarSwarmConfig(**out)  # all together accepted
    return out


def drive(env, poses, policy, steps: int) -> Drive:
    """Reset ``env`` to ``poses``, apply ``policy(base_env)`` (an action array) for ``steps`` steps."""
    base = env.unwrapped
    cfg = base.config
    h = cfg.half_lengths
    thickness = 2.0 * cfg.bar_radius
    env.reset(seed=0, options={"poses": np.asarray(poses, dtype=float)})
    pairs = complete_edges(cfg.n_bars)
    out = Drive(0.0, np.inf, True, np.zeros((2, 3)), h[:2].copy())
    for _ in range(steps):
        _, reward, _, _ = base.step_array(policy(base))
        state = base._world.state()
        d = bar_distance(state[pairs[:, 0], :3], state[pairs[:, 1], :3], h[pairs[:, 0]], h[pairs[:, 1]])
        out.finite &= bool(np.isfinite(reward).all() and np.isfinite(state).all())
        out.min_distance = min(out.min_distance, float(d.min()))
        k = int(np.argmin(d))
        if (thickness - d[k]) / thickness > out.worst:
            out.worst = float((thickness - d[k]) / thickness)
            out.worst_poses = state[pairs[k], :3].copy()
            out.worst_half_lengths = h[pairs[k]].copy()
    return out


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


def crush(seed: int, steps: int = 250, unicycle: bool = False, n_bars: int = 10, **kwargs) -> Drive:
    """``n_bars`` bars from the seeded default spawn, all driven into a pile at the origin."""
    if unicycle:
        kwargs["embodiment"] = "unicycle"
    env = barswarm_v0.parallel_env(n_bars=n_bars, **kwargs)
    env.reset(seed=seed)
    return drive(env, env.unwrapped.poses, crush_unicycles if unicycle else crush_bars, steps)


def crowd_bars(base) -> np.ndarray:
    """Every bar at full speed towards the swarm's centroid (in its own frame), turning at +1 and -1."""
    state = base._world.state()
    to_centre = state[:, :2].mean(axis=0) - state[:, :2]
    to_centre /= np.linalg.norm(to_centre, axis=1, keepdims=True) + 1e-12
    cos, sin = np.cos(state[:, 2]), np.sin(state[:, 2])
    forward = cos * to_centre[:, 0] + sin * to_centre[:, 1]
    side = cos * to_centre[:, 1] - sin * to_centre[:, 0]
    return np.column_stack((forward, side, (-1.0) ** np.arange(len(state))))


def crowd(n_bars: int, seed: int, steps: int = 400, **kwargs) -> Drive:
    """``n_bars`` bars from the seeded spawn of ``sized_kwargs(n_bars)``, pressed into a crowd at their centroid."""
    env = barswarm_v0.parallel_env(**{**sized_kwargs(n_bars), **kwargs})
    env.reset(seed=seed)
    return drive(env, env.unwrapped.poses, crowd_bars, steps)


def fastest(embodiment: str = "bar") -> dict:
    """Top accepted speed: a bar point (a robot) travels max_step_travel of its radius per physics step,
    or a bar's midpoint max_step_translation of it, whichever binds first."""
    cfg = BarSwarmConfig(embodiment=embodiment)
    limit = cfg.max_step_travel / cfg.physics_dt * (1 - 1e-9)
    if embodiment == "unicycle":
        return {"embodiment": embodiment,
                "robot_max_speed": limit * cfg.robot_radius - cfg.robot_max_turn_rate * cfg.control_offset}
    travel = (limit * cfg.bar_radius - cfg.max_turn_rate * cfg.half_length) / np.sqrt(2)
    translation = cfg.max_step_translation * cfg.bar_radius / (np.sqrt(2) * cfg.physics_dt) * (1 - 1e-9)
    return {"max_speed": min(travel, translation)}


def settings(embodiment: str = "bar") -> dict[str, dict]:
    """Named configs of the sweep: defaults, strongest actuators, fastest bars at the strongest actuators."""
    base = {"embodiment": embodiment} if embodiment == "unicycle" else {}
    return {
        "default": base,
        "largest_actuators": largest_accepted(**base),
        "largest_actuators_fastest": largest_accepted(**fastest(embodiment)),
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
            worst = np.array([r.worst for r in runs])
            rows.append({
                "setting": name,
                "embodiment": "unicycle" if unicycle else "bar",
                "drives": len(runs),
                "max_penetration": float(worst.max()),
                "p90_penetration": float(np.percentile(worst, 90)),
                "median_penetration": float(np.median(worst)),
                "min_distance": float(min(r.min_distance for r in runs)),
                "all_finite": all(r.finite for r in runs),
            })
            print(f"{name:32s} {rows[-1]['embodiment']:8s} max {worst.max():.3f} p90 "
                  f"{rows[-1]['p90_penetration']:.3f} min d {rows[-1]['min_distance']:.4f}", flush=True)
    for n in args.crowd_sizes:
        runs = [crowd(n, seed) for seed in range(args.crowd_seeds)]
        worst = np.array([r.worst for r in runs])
        rows.append({
            "setting": f"crowd N={n}",
            "embodiment": "bar",
            "drives": len(runs),
            "max_penetration": float(worst.max()),
            "p90_penetration": float(np.percentile(worst, 90)),
            "median_penetration": float(np.median(worst)),
            "min_distance": float(min(r.min_distance for r in runs)),
            "all_finite": all(r.finite for r in runs),
        })
        print(f"{rows[-1]['setting']:32s} bar      max {worst.max():.3f} min d {min(r.min_distance for r in runs):.4f}",
              flush=True)
    emit_json({"machine": machine(), "seconds": time.perf_counter() - t0, "rows": rows}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
