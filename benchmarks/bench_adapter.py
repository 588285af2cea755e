"""PPO rollout collection speed: the native parameter-sharing VecEnv against the SuperSuit route.

Every route presents M copies x N bars as one SB3 VecEnv; the same PPO (same
network, torch on one thread) collects the same number of rollout steps through
each, timed on ``collect_rollouts`` alone (no gradient steps). Routes: the native
``BarSwarmVecEnv`` with each ``--n-workers`` (0: all copies in this process) and
SuperSuit's ``concat_vec_envs_v1`` with each ``--supersuit-cpus`` (0: in process), and with
``--sizes`` the varied-size route (``training.sb3.mixed_sizes.MixedSizeVecEnv``: M copies of each
size, all padded to the largest N - 1 slots).
Two reference routes: "physics only" steps the same bare pymunk worlds with the
actions and returns zeros (no observations, rewards or dicts), the most any
adapter over this physics could collect in one process; "no env" returns zeros
at once, what PPO's own loop costs. Repeats are interleaved across routes and the best of each is kept, so
a slow spell of a shared machine hits every route alike. Prints a table, then
JSON (also written to --out). Never asserts.

    python -m benchmarks.bench_adapter
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .report import emit_json, machine


def physics_only_vec_env(n_envs: int, physics: bool = True, **env_kwargs):
    """A VecEnv of ``n_envs`` bare worlds: actions drive the control bodies; obs, rewards, dones are zeros.

    ``physics=False`` skips the worlds too: what PPO's own rollout loop costs with an env that costs nothing.
    """
    from stable_baselines3.common.vec_env import VecEnv

    from barswarm_env import barswarm_v0
    from barswarm_env.physics import make_world
    from barswarm_env.scenarios import sample_poses

    class PhysicsOnlyVecEnv(VecEnv):
        def __init__(self):
            env = barswarm_v0.parallel_env(**env_kwargs).unwrapped
            self.config, self.n = env.config, env.config.n_bars
            self.worlds = [make_world(self.config) for _ in range(n_envs)]
            rng = np.random.default_rng(0)
            for world in self.worlds:
                world.set_poses(sample_poses(self.config, rng))
            super().__init__(n_envs * self.n, env.observation_space("bar_0"), env.action_space("bar_0"))
            self._zeros = np.zeros((self.num_envs, self.observation_space.shape[0]), np.float32)
            cfg = self.config
            self._scale = np.array((cfg.max_speed, cfg.max_speed, cfg.max_turn_rate))
            self._states = [world.state() for world in self.worlds]

        def reset(self):
            return self._zeros.copy()

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            n = self.n
            # bars keep their velocity; controls get the (unrotated) action
            for m, world in enumerate(self.worlds if physics else ()):
                world.command_buffer[:n] = self._states[m][:, 3:6]
                world.command_buffer[n:] = np.clip(self._actions[m * n : (m + 1) * n], -1, 1) * self._scale
                world.advance()
                self._states[m] = world.state()
            zeros = np.zeros(self.num_envs, np.float32)
            return self._zeros.copy(), zeros, zeros.astype(bool), [{} for _ in range(self.num_envs)]

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [None for _ in self._get_indices(indices)]

        def set_attr(self, attr_name, value, indices=None):
            pass

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return PhysicsOnlyVecEnv()


class Route:
    """One VecEnv and a PPO on it, ready to time ``collect_rollouts``."""

    def __init__(self, name: str, processes: int, make_env, n_steps: int):
        from stable_baselines3 import PPO

        self.name, self.processes = name, processes
        self.venv = make_env()
        self.model = PPO("MlpPolicy", self.venv, n_steps=n_steps, batch_size=n_steps, n_epochs=1, seed=0, device="cpu")
        _, self.callback = self.model._setup_learn(total_timesteps=10**9, callback=None)
        self.callback.on_training_start(locals(), globals())
        self.n_steps = n_steps
        self.best = float("inf")
        self.collect()  # warm-up

    def collect(self) -> float:
        model = self.model
        t0 = time.perf_counter()
        model.collect_rollouts(model.env, self.callback, model.rollout_buffer, n_rollout_steps=self.n_steps)
        seconds = time.perf_counter() - t0
        self.best = min(self.best, seconds)
        return seconds

    def result(self) -> dict:
        slots = self.model.env.num_envs
        return {
            "route": self.name,
            "processes": self.processes,
            "slots": slots,
            "seconds": self.best,
            "agent_steps_per_s": self.n_steps * slots / self.best,
        }


def comma_separated_ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v != ""]


def main(argv=None) -> int:
    from training.sb3.train import TrainArgs

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-envs", type=int, default=TrainArgs.n_envs, help="copies M of the env (the training recipe's)")
    p.add_argument("--n-bars", type=int, default=10)
    p.add_argument("--n-steps", type=int, default=256, help="rollout steps per slot")
    p.add_argument("--repeats", type=int, default=5)
    ints = comma_separated_ints
    p.add_argument("--n-workers", type=ints, default=[0, 1], help="native routes: worker processes, comma-separated")
    p.add_argument("--supersuit-cpus", type=ints, default=[0], help="SuperSuit routes: num_cpus, comma-separated")
    p.add_argument("--sizes", type=ints, default=[], help="varied-size route: swarm sizes, comma-separated (3,5,10,20)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if not args.n_workers or not all(0 <= w < args.n_envs for w in args.n_workers):
        p.error(f"--n-workers {args.n_workers} is invalid: each must be from 0 to --n-envs - 1 = {args.n_envs - 1}")
    if not args.supersuit_cpus or min(args.supersuit_cpus) < 0:
        p.error(f"--supersuit-cpus {args.supersuit_cpus} is invalid: give counts >= 0, such as 0 or 0,2")
    import torch
    from tqdm import tqdm

    from training.sb3.vec_env import BarSwarmVecEnv, make_supersuit_vec_env

    torch.set_num_threads(1)  # torch on one core; the env routes decide how many processes they use
    kwargs = {"n_bars": args.n_bars, "max_cycles": 500}
    routes = []
    for w in args.n_workers:
        make = lambda w=w: BarSwarmVecEnv(n_envs=args.n_envs, seed=0, n_workers=w, **kwargs)  # noqa: E731
        routes.append(Route(f"native, {w} workers", 1 + w, make, args.n_steps))
    make = lambda: physics_only_vec_env(args.n_envs, **kwargs)  # noqa: E731
    routes.append(Route("physics only (reference)", 1, make, args.n_steps))
    make = lambda: physics_only_vec_env(args.n_envs, physics=False, **kwargs)  # noqa: E731
    routes.append(Route("no env (reference)", 1, make, args.n_steps))
    if args.sizes:
        from barswarm_env import make_config
        from training.sb3.mixed_sizes import MixedSizeVecEnv

        make = lambda: MixedSizeVecEnv(make_config(**kwargs), args.sizes, n_envs=args.n_envs, seed=0)  # noqa: E731
        routes.append(Route(f"varied sizes {','.join(map(str, args.sizes))}", 1, make, args.n_steps))
    for cpus in args.supersuit_cpus:
        make = lambda c=cpus: make_supersuit_vec_env(n_envs=args.n_envs, seed=0, num_cpus=c, **kwargs)  # noqa: E731
        routes.append(Route(f"supersuit, num_cpus={cpus}", 1 + cpus, make, args.n_steps))
    for _ in tqdm(range(args.repeats), desc="repeats", file=sys.stderr):
        for route in routes:
            route.collect()
    for route in routes:
        route.venv.close()
    rows = [route.result() for route in routes]
    supersuit = max((r for r in rows if r["route"].startswith("supersuit")), key=lambda r: r["agent_steps_per_s"])
    for r in rows:
        r["over_best_supersuit"] = r["agent_steps_per_s"] / supersuit["agent_steps_per_s"]
    native = {r["processes"] - 1: r for r in rows if r["route"].startswith("native")}
    physics_only = next(r for r in rows if r["route"].startswith("physics only"))
    for r in rows:
        r["us_per_step"] = 1e6 * r["seconds"] / args.n_steps
    best_native = max(native.values(), key=lambda r: r["agent_steps_per_s"])
    result = {
        "machine": machine(),
        "config": vars(args),
        "rows": rows,
        "native_over_supersuit": best_native["over_best_supersuit"],
        "in_process_native_over_supersuit": native[0]["over_best_supersuit"] if 0 in native else None,
        "physics_only_over_supersuit": physics_only["over_best_supersuit"],
    }
    print(f"{'route':>26} {'processes':>9} {'slots':>6} {'agent-steps/s':>14} {'/ best SuperSuit':>17} {'us/step':>8}")
    for r in rows:
        print(
            f"{r['route']:>26} {r['processes']:>9} {r['slots']:>6} {r['agent_steps_per_s']:>14,.0f} "
            f"{r['over_best_supersuit']:>17.2f} {r['us_per_step']:>8.0f}"
        )
    print(f"native_over_supersuit (best of each): {result['native_over_supersuit']:.2f}")
    print(f"physics_only_over_supersuit (the one-process ceiling): {result['physics_only_over_supersuit']:.2f}")
    emit_json(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
