"""The teacher of the imitation phase: which policy labels the expert demonstrations and DAgger's states.

``Teacher(name, env)`` names a registered policy (``baselines.policies.make_policy``: ``"expert"``, the
scenario's expert, by default; ``"expert+shield"``, the expert wearing the safety filter; any other name) and
env config overrides that only the teacher's law reads (``env=(("repulsion", 0.06),)``: the expert's law
with a larger repulsion gain). ``Teacher.build(config)`` returns the labelling function ``observations ->
actions`` for the env of ``config``: the policy is built on its own env, of ``config`` with the overrides
(the *teacher env*, reset once and never stepped by the rollout), and acts on the rollout env's
observations. So a teacher sees exactly what the learner sees, and nothing else:

* an override must leave the observation and the agents alone (the teacher reads the learner's
  observation rows): a field that changes the observation layout, the action space or the agents is
  refused (``ValueError`` naming the field);
* a teacher that reads env state beyond the observations (poses, velocities of the env it was built on)
  would label from the teacher env's state, which is not the rollout's; ``check_observation_only``
  refuses it: two copies of the teacher, built on two teacher envs in different states, must give
  the same actions on the same observations.

The default (``Teacher()``) gives the labels of the scenario's expert on the rollout env bit for bit: the
expert's action is a function of the observation and the config only (``baselines.swarm_law``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The teacher's default: the scenario's expert (``baselines.experts``).
DEFAULT_TEACHER = "expert"
#: Reset seeds of the two teacher envs of ``check_observation_only`` (any two different seeds do).
PROBE_SEEDS = (0, 1)


@dataclass(frozen=True)
class Teacher:
    """A registered policy name and the env config overrides its law reads (``(field, value)`` pairs)."""

    name: str = DEFAULT_TEACHER
    env: tuple = ()

    @property
    def overrides(self) -> dict:
        return dict(self.env)

    @property
    def is_default(self) -> bool:
        return self.name == DEFAULT_TEACHER and not self.env

    def as_dict(self) -> dict:
        return {"name": self.name, "env": self.overrides}

    def check_name(self) -> None:
        """``ValueError`` unless ``name`` is a registered policy (``+shield`` allowed)."""
        from baselines.policies import POLICIES, base_name

        if not isinstance(self.name, str) or base_name(self.name) not in POLICIES:
            raise ValueError(
                f"teacher={self.name!r} is invalid: must be a registered policy name (optionally NAME+shield), one of "
                f"{', '.join(POLICIES)}"
            )

    def teacher_config(self, config):
        """``config`` with the overrides; ``ValueError`` naming a bad field or value, or a field that changes what the
        teacher observes or commands (observation layout, scenario blocks, action space, agents)."""
        from barswarm_env import make_config

        base = config.to_dict()
        unknown = [key for key in self.overrides if key not in base]
        if unknown:
            raise ValueError(f"teacher env field {unknown[0]!r} is invalid: not an env config field")
        reference = interface(config)
        for key, value in self.overrides.items():
            try:
                single = make_config(**{**base, key: value})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"teacher env {key}={value!r} is invalid: {exc}") from None
            if interface(single) != reference:
                raise ValueError(
                    f"teacher env field {key!r} is invalid: {key}={value!r} changes the observation layout, the "
                    "action space or the agents, and the teacher reads the learner's observations; allowed: fields "
                    "that leave them alone (law gains such as repulsion, attraction, consensus_gain)"
                )
        try:
            return make_config(**{**base, **self.overrides})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"teacher env {self.overrides!r} is invalid: {exc}") from None

    def build(self, config):
        """The labelling policy ``observations -> actions`` for the env of ``config`` (checked: ``check``)."""
        from barswarm_env import barswarm_v0
        from baselines.policies import make_policy

        self.check_name()
        env = barswarm_v0.parallel_env(config=self.teacher_config(config))
        env.reset(seed=PROBE_SEEDS[0])
        return make_policy(self.name, env)

    def check(self, config) -> None:
        """Every check of ``build`` and ``check_observation_only`` on ``config``'s env; ``ValueError``."""
        self.check_name()
        check_observation_only(self, config)


def interface(config) -> tuple:
    """What a policy on ``config``'s env reads and writes: the agents, the observation layout with its scenario
    blocks, the observation and action widths."""
    from barswarm_env import barswarm_v0

    env = barswarm_v0.parallel_env(config=config)
    base = env.unwrapped
    agent = base.possible_agents[0]
    lay = base.obs_layout
    slices = {k: (s.start, s.stop) for k, s in getattr(base, "scenario_slices", {}).items()}
    out = (
        tuple(base.possible_agents), lay.n_slots, tuple(f.name for f in lay.body_fields), lay.size,
        tuple(sorted(slices.items())), base.observation_space(agent).shape, base.action_space(agent).shape,
    )  # fmt: skip
    env.close()
    return out


def check_observation_only(teacher: Teacher, config) -> None:
    """``ValueError`` if ``teacher`` reads env state beyond the observations: two copies, built on teacher envs reset
    from different seeds, must agree exactly on the observations of a third env of ``config``."""
    from barswarm_env import barswarm_v0
    from baselines.policies import make_policy

    teacher_config = teacher.teacher_config(config)
    copies = []
    for seed in PROBE_SEEDS:
        env = barswarm_v0.parallel_env(config=teacher_config)
        env.reset(seed=seed)
        copies.append((env, make_policy(teacher.name, env)))
    probe = barswarm_v0.parallel_env(config=config)
    observations, _ = probe.reset(seed=PROBE_SEEDS[-1] + 1)
    first, second = (policy(observations) for _, policy in copies)
    for env, _ in copies:
        env.close()
    probe.close()
    if any(not np.array_equal(np.asarray(first[a]), np.asarray(second[a])) for a in observations):
        raise ValueError(
            f"teacher={teacher.name!r} is invalid: its actions depend on the env it was built on, not only on the "
            "observations (a teacher must be decentralised on the observation)"
        )
