"""Record a policy's actions once, with the time the policy took, so the env can be timed replaying them.

``bench_step``, ``bench_expert`` and ``bench_filter`` time ``env.step`` on a replay of actions made
beforehand: generating them inside the timed loop would charge the env with the policy's
cache pollution.
"""

from __future__ import annotations

from collections.abc import Callable


def record_plan(env, policy, more: Callable[[int, float], bool], clock: Callable[[], float], warmup: int = 5):
    """(actions, policy seconds): ``warmup`` steps (compiling kernels, warming caches), then a fresh
    ``reset(seed=0)`` and steps while ``more(len(actions), policy_seconds)``, timing ``policy`` with ``clock``.
    The env is reset to seed 0 again at the end, ready for the replay."""
    obs, _ = env.reset(seed=0)
    for _ in range(warmup):
        obs, *_ = env.step(policy(obs))
    obs, _ = env.reset(seed=0)
    plan, policy_time = [], 0.0
    while more(len(plan), policy_time):
        t0 = clock()
        act = policy(obs)
        policy_time += clock() - t0
        plan.append(act)
        obs, *_ = env.step(act)
    env.reset(seed=0)
    return plan, policy_time


def replay_seconds(env, plan, clock: Callable[[], float]) -> float:
    """Seconds ``env.step`` takes over ``plan`` (the env already reset where the plan starts), by ``clock``."""
    spent = 0.0
    for act in plan:
        t0 = clock()
        env.step(act)
        spent += clock() - t0
    return spent
