"""What a gated set policy's gate does over an episode (``python -m training.gate_probe``).

Runs a gated set policy (``training.sb3.gate``; ``--model``, default the shipped ``pretrained_set``)
deterministically on ``sized_kwargs(--size)`` from ``reset(seed=--seed)`` and prints, every ``--every``
steps, the quantiles (10 %, 50 %, 90 %) over the bars of the gate g, the clearance of the slot that sets
g (the arg-min slot) and the mean |action| of the head's proposal a, of the executed a * g and of the
expert's action on the same observations (the expert only labels; the policy acts). ``--all-slots``
gives the policy every slot instead of its trained count (``training.sb3.slot_limit``). The printed
rows are also written as JSON lines to ``--out`` when given.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

QUANTILES = (0.1, 0.5, 0.9)
PROG = "python -m training.gate_probe"


def probe_rows(policy, env, expert, seed: int, every: int):
    """Yield one record per probed step (see the module) while ``policy`` runs an episode of ``env``."""
    import torch

    from .sb3.slot_limit import extractor_widths, nearest_slots

    net = policy.model.policy
    if not hasattr(net, "gate_net"):
        raise ValueError(f"model {policy.name!r} has no gate: train it with --set-gate")
    agents = env.unwrapped.possible_agents
    obs, _ = env.reset(seed=seed)
    step = 0
    while env.agents:
        stacked = np.stack([obs[a] for a in agents]).astype(np.float32)
        actions = policy.act(stacked)
        if step % every == 0:
            seen = (
                stacked
                if policy.max_slots is None
                else nearest_slots(stacked, *extractor_widths(policy.model), policy.max_slots)
            )
            with torch.no_grad():
                x_obs = torch.as_tensor(seen)
                head = net.action_net(net.mlp_extractor.forward_actor(net.extract_features(x_obs)))
                per_slot, x = net.slot_gates(x_obs, head)
                g, arg = per_slot.min(dim=1)
                clearance = x[..., 0].gather(1, arg).squeeze(1)
            labels = expert(obs)
            yield {
                "step": step,
                "slots_read": int(per_slot.shape[1]),
                "gate": [float(q) for q in np.quantile(g.numpy(), QUANTILES)],
                "argmin_clearance": [float(q) for q in np.quantile(clearance.numpy(), QUANTILES)],
                "head_abs": float(np.abs(head.numpy()).mean()),
                "executed_abs": float(np.abs(actions).mean()),
                "expert_abs": float(np.abs(np.stack([labels[a] for a in agents])).mean()),
            }
        obs, *_ = env.step({a: actions[i] for i, a in enumerate(agents)})
        step += 1


def build_parser() -> argparse.ArgumentParser:
    from baselines.evaluation.command_line import OneLineParser

    p = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="a gated set-policy run (default: the shipped pretrained_set)")
    p.add_argument("--size", type=int, default=100, help="number of bars, through sized_kwargs (default 100)")
    p.add_argument("--seed", type=int, default=200, help="reset seed (default 200, a tuning seed)")
    p.add_argument("--every", type=int, default=100, help="probe every this many steps (default 100)")
    p.add_argument("--all-slots", action="store_true", help="give the policy every slot, not its trained count")
    p.add_argument("--out", default=None, help="also write the rows as JSON lines to this file")
    return p


def main(argv=None) -> int:
    from baselines.evaluation.command_line import check_seed, fail

    args = build_parser().parse_args(argv)
    try:
        check_seed(args.seed)
        for name in ("size", "every"):
            if getattr(args, name) < 1:
                raise ValueError(f"--{name}={getattr(args, name)} is invalid: must be >= 1")
        rows = _run(args)
    except (ValueError, FileNotFoundError) as exc:
        return fail(PROG, exc)
    if args.out:
        with open(args.out, "w") as out:
            out.writelines(json.dumps(row) + "\n" for row in rows)
    return 0


def _run(args) -> list[dict]:
    from barswarm_env import barswarm_v0
    from barswarm_env.sizing import sized_kwargs
    from baselines.policies import make_policy

    from .pretrained_policy import PRETRAINED_SET_DIR
    from .sb3.policy import load_policy

    env = barswarm_v0.parallel_env(**sized_kwargs(args.size))
    policy = load_policy(args.model or PRETRAINED_SET_DIR, env=env, all_slots=args.all_slots)
    expert = make_policy("expert", env, seed=0)
    rows = []
    for row in probe_rows(policy, env, expert, args.seed, args.every):
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
