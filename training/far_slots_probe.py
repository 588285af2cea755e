"""What the expert loses on its nearest K slots, and what a pooled cue of the rest gives back
(``python -m training.far_slots_probe``).

A set policy reads at most the slots it was trained on, the nearest (``training.sb3.slot_limit``). This
probe asks the same of the expert. ``NearestSlotsExpert`` runs the law (``SwarmLawPolicy``'s numpy
reference) on each bar's nearest ``keep`` slots, as if the others were absent, and can add a cue pooled over
the slots beyond them, before the law's gain, saturation, step-size control and clearance guard:

* ``pull``: their attraction with each far bar taken at its midpoint, ``attraction`` times the sum of their
  relative positions (the quadratic attraction's gradient, with the closest points replaced by midpoints);
* ``turn``: the sum of their consensus torques (``consensus_torque`` of their relative orientations).

Both are sums of observation fields over slots, which a policy can pool without a per-slot encoder.
The policies are registered as ``nearest_expert`` (no cue), ``nearest_expert_pull`` and
``nearest_expert_pull_turn``. The command then runs ``barswarm-eval`` (``baselines.evaluate``) with its other
arguments, so the tables and files are the evaluation's:

    python -m training.far_slots_probe --keep 49 --policies nearest_expert_pull_turn --sizes 100 --seed 200
"""

from __future__ import annotations

import argparse

import numpy as np

from barswarm_env.metrics import consensus_torque
from barswarm_env.observations import NEIGHBOR
from baselines.policies import register_policy
from baselines.swarm_law import SwarmLawPolicy, local_law, neighbourhood

PROG = "python -m training.far_slots_probe"
#: Policy name -> the cue terms it adds (see the module).
CUES = {"nearest_expert": (), "nearest_expert_pull": ("pull",), "nearest_expert_pull_turn": ("pull", "turn")}


class NearestSlotsExpert(SwarmLawPolicy):
    """The expert on each bar's nearest ``keep`` slots, plus the ``cue`` terms of the slots beyond (the module)."""

    def __init__(self, env, keep: int, cue: tuple[str, ...] = ()):
        super().__init__(env)
        unknown = set(cue) - {"pull", "turn"}
        if unknown:
            raise ValueError(f"cue={tuple(cue)!r} is invalid: its terms must be 'pull' or 'turn'")
        self.keep, self.cue = check_keep(keep), tuple(cue)
        self.compiled = False  # the numpy reference: its terms are reachable

    def far_cue(self, obs: np.ndarray) -> np.ndarray:
        """(N, 3) the body-frame cue of the slots beyond ``keep`` (zeros for the terms not in ``cue``)."""
        far = self.layout.neighbor_block(np.asarray(obs, dtype=float))[:, self.keep :]
        present = far[..., NEIGHBOR.present][..., 0] > 0.5
        cue = np.zeros((len(obs), 3))
        if "pull" in self.cue:
            rel = np.where(present[..., None], far[..., NEIGHBOR.rel_position], 0.0)
            cue[:, :2] = self.config.attraction * rel.sum(axis=1)
        if "turn" in self.cue:
            sin, cos = far[..., NEIGHBOR.rel_orientation][..., 0], far[..., NEIGHBOR.rel_orientation][..., 1]
            torque = consensus_torque(np.arctan2(sin, cos), self.config.consensus_gain, self.config.consensus)
            cue[:, 2] = np.where(present, torque, 0.0).sum(axis=1)
        return cue

    def body_velocity(self, obs: np.ndarray) -> np.ndarray:
        near = np.array(obs, dtype=float)  # a copy: the slots beyond keep are marked absent in it
        block = self.layout.neighbor_block(near).copy()
        block[:, self.keep :, NEIGHBOR.present] = 0.0
        near[:, self.layout.neighbors] = block.reshape(len(near), -1)
        nbh = neighbourhood(near, self.layout)
        velocity, d, rate = local_law(nbh, self.config, self.settings)
        return self.limited(nbh, velocity + self.far_cue(obs), d, rate)


def check_keep(keep) -> int:
    """``keep`` as an int >= 1, else ``ValueError`` / ``TypeError`` naming it."""
    if isinstance(keep, bool) or not isinstance(keep, (int, np.integer)):
        raise TypeError(f"keep={keep!r} is invalid: must be an int >= 1 (slots read by the law)")
    if keep < 1:
        raise ValueError(f"keep={keep} is invalid: must be >= 1 (slots read by the law)")
    return int(keep)


def register(keep: int) -> None:
    """Register the ``CUES`` policies with ``keep`` slots for ``barswarm-eval``."""
    for name, cue in CUES.items():
        terms = " + ".join(cue) or "no cue"
        description = f"the expert on its nearest {keep} slots ({terms} of the others; training.far_slots_probe)"
        register_policy(name, description, lambda env, seed=0, cue=cue: NearestSlotsExpert(env, keep, cue))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--keep", type=int, required=True, help="slots the law reads, the nearest (>= 1)")
    args, rest = p.parse_known_args(argv)
    try:
        check_keep(args.keep)
    except ValueError as exc:
        p.error(f"--keep: {exc}")
    register(args.keep)
    from baselines.evaluation.cli import main as evaluate

    return evaluate(rest)


if __name__ == "__main__":
    raise SystemExit(main())
