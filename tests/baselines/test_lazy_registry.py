"""The experts' and adapters' registries (``baselines.lazy_registry``): lazy paths, checks, built-ins kept."""

import pytest

from baselines import adapter_registry, experts
from baselines.adapters import BarExpert, ExpertAdapter
from baselines.lazy_registry import LazyRegistry
from baselines.orchard_expert import OrchardExpertPolicy
from baselines.swarm_law import SwarmLawPolicy


def _registry():
    return LazyRegistry(
        "scenario", "expert", "walled_square", {"built": "baselines.swarm_law:SwarmLawPolicy"}, callable, "a callable"
    )


def test_a_path_is_imported_on_first_use_and_kept():
    registry = _registry()
    registry.register("later", "baselines.orchard_expert:OrchardExpertPolicy")
    assert registry._entries["later"] == "baselines.orchard_expert:OrchardExpertPolicy"  # not imported yet
    assert registry.get("later") is OrchardExpertPolicy and registry._entries["later"] is OrchardExpertPolicy
    assert registry.names() == ("built", "later") and "later" in registry and "other" not in registry


def test_bad_names_paths_and_targets_are_refused_naming_them():
    registry = _registry()
    with pytest.raises(ValueError, match="scenario name 'not a name' is invalid: must be an identifier"):
        registry.register("not a name", "a:b")
    with pytest.raises(ValueError, match="expert path 'no_colon' is invalid: must be 'module:Class'"):
        registry.register("x", "no_colon")
    with pytest.raises(TypeError, match="expert of 'x' must be a 'module:Class' path or a callable, got 3"):
        registry.register("x", 3)


def test_built_ins_stay_and_registered_ones_go():
    registry = _registry()
    with pytest.raises(ValueError, match="the expert of scenario 'built' is built in"):
        registry.unregister("built")
    registry.register("mine", SwarmLawPolicy)
    registry.unregister("mine")
    assert "mine" not in registry


def test_the_two_registries_of_baselines():
    assert experts.expert_for("orchard_transit") is OrchardExpertPolicy
    assert experts.expert_for("random") is SwarmLawPolicy  # no entry: the paper's law
    with pytest.raises(ValueError, match="the adapter of embodiment 'bar' is built in"):
        adapter_registry.unregister_adapter("bar")
    with pytest.raises(TypeError, match="an ExpertAdapter"):
        adapter_registry.register_adapter("towed_bar", object())

    class Bar:
        embodiment = "bar"

    assert isinstance(adapter_registry.expert_adapter(Bar()), BarExpert)
    assert isinstance(adapter_registry.expert_adapter(Bar()), ExpertAdapter)
