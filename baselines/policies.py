"""Policies by name, for the evaluation and comparison command lines: a registry that other packages add to.

``make_policy(name, env, seed)`` builds one; ``POLICIES`` maps every name to a one-line
description. The built-in policies are registered below. Packages above ``baselines``
add theirs with ``register_policy`` — ``training`` registers ``pretrained`` (the shipped
learned policy) when it is imported, and names the same module under the ``barswarm.policies``
entry point group of ``pyproject.toml``, which ``POLICIES`` loads on first use. So
``barswarm-eval --policies pretrained`` works while ``baselines`` never imports ``training``
(tests/test_layering.py). A plug-in whose package is not installed is left out. Any name
followed by ``+shield`` (``expert+shield``) is that policy wearing the safety filter.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from importlib import metadata

from .experts import make_expert
from .simple import IdlePolicy, PointMassPolicy, RandomPolicy
from .swarm_law import ExpertSettings, SwarmLawPolicy

#: Entry point group of the policy plug-ins (each entry point names a module that calls ``register_policy``).
ENTRY_POINT_GROUP = "barswarm.policies"

DEFAULT_POLICIES = ("expert", "point_mass", "random", "idle")


class PolicyRegistry(Mapping):
    """name -> description, with a factory ``(env, seed) -> policy`` per name; plug-ins load on first read."""

    def __init__(self):
        self._descriptions: dict[str, str] = {}
        self._factories: dict[str, Callable] = {}
        self._plugins_loaded = False

    def register(self, name: str, description: str, factory: Callable) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"policy name {name!r} is invalid: must be a non-empty string")
        self._descriptions[name] = " ".join(description.split())
        self._factories[name] = factory

    def load_plugins(self) -> None:
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
            try:
                entry.load()  # the module registers its policies on import
            except ImportError:  # that package (e.g. training) is not installed: its policies are absent
                continue

    def factory(self, name: str) -> Callable:
        self.load_plugins()
        if name not in self._factories:
            raise ValueError(f"unknown policy {name!r}: choose from {', '.join(self)}")
        return self._factories[name]

    def __getitem__(self, name: str) -> str:
        self.load_plugins()
        return self._descriptions[name]

    def __iter__(self) -> Iterator[str]:
        self.load_plugins()
        return iter(self._descriptions)

    def __len__(self) -> int:
        self.load_plugins()
        return len(self._descriptions)

    def __repr__(self) -> str:
        return f"PolicyRegistry({', '.join(self)})"


POLICIES = PolicyRegistry()


def register_policy(name: str, description: str, factory: Callable) -> None:
    """Add (or replace) policy ``name``: ``factory(env, seed)`` returns a ``policy(observations) -> actions``."""
    POLICIES.register(name, description, factory)


#: A policy name with this suffix is that policy wearing the safety filter (``baselines.safety``).
SHIELD_SUFFIX = "+shield"


def base_name(name: str) -> str:
    """``name`` without the ``SHIELD_SUFFIX`` (the registered policy it names)."""
    return name[: -len(SHIELD_SUFFIX)] if isinstance(name, str) and name.endswith(SHIELD_SUFFIX) else name


def make_policy(name: str, env, seed: int = 0):
    """Policy ``name`` for ``env``; ``<name>+shield``: policy ``name`` wearing the safety filter."""
    policy = POLICIES.factory(base_name(name))(env, seed)
    if name != base_name(name):
        from .safety import shielded

        return shielded(policy, env)
    return policy


def _orchard_expert(env):
    from .orchard_expert import OrchardExpertPolicy

    return OrchardExpertPolicy(env)


register_policy(
    "expert",
    "the paper's law (sign-corrected, env's barrier), saturated, with step-size control and clearance guard "
    "(the scenario's own expert where it registers one, baselines.experts: on an orchard, orchard_expert)",
    lambda env, seed: make_expert(env),
)
register_policy(
    "orchard_expert",
    "orchard scenarios: the expert plus trunk barriers and the goal attraction (beyond the paper)",
    lambda env, seed: _orchard_expert(env),
)
register_policy(
    "expert_robust",
    "the expert robust to imperfect sensing (beyond the paper): its clearance guard keeps a margin of the "
    "configured sensing noise and plans over the observation and command delays; the expert at zero noise",
    lambda env, seed: SwarmLawPolicy(env, ExpertSettings(robust=True)),
)
register_policy(
    "expert_bare",
    "the paper's law (sign-corrected), saturated only",
    lambda env, seed: SwarmLawPolicy(env, ExpertSettings(clearance_guard=False, step_candidates=())),
)
register_policy(
    "printed_law",
    "the law as printed in the paper (consensus sign wrong), saturated, clearance-guarded",
    lambda env, seed: SwarmLawPolicy(env, ExpertSettings(printed_sign=True, step_candidates=())),
)
register_policy(
    "point_mass", "midpoint-distance aggregation law of the paper's ref. [26]", lambda env, seed: PointMassPolicy(env)
)
register_policy("random", "uniform random actions", lambda env, seed: RandomPolicy(env, seed))
register_policy("idle", "zero actions", lambda env, seed: IdlePolicy(env))


def _charge(env):
    from .safety.charge import ChargePolicy

    return ChargePolicy(env)


register_policy(
    "charge",
    "adversarial test policy: every bar drives at full speed at its nearest observed neighbour, turning at full rate",
    lambda env, seed: _charge(env),
)
