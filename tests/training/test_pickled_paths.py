"""Every ``training`` class a saved file pickles by module path still imports from that path.

SB3's ``model.zip`` cloudpickles ``policy_class``, ``policy_kwargs`` and the schedules, and
its ``vecnormalize.pkl`` and RLlib's ``*.pkl`` are pickles: each names the classes it needs
as ``module`` + ``name``. The shipped MLP (``training/pretrained_mlp``) and the old runs in
``tests/fixtures`` were written before training/ had its trainer packages (the shipped set
policy was retrained after); the names their pickles hold are read opcode by opcode
(``pickletools``: nothing is unpickled) and looked up.
The shipped set policy is then unpickled the way SB3's own ``PPO.load`` would, and must give
today's classes.
"""

from __future__ import annotations

import base64
import importlib
import json
import pathlib
import pickle
import pickletools
import zipfile

import pytest

from tests.support.optional import require

ROOT = pathlib.Path(__file__).resolve().parents[2]
SAVED = [
    *sorted((ROOT / "training").glob("pretrained*/*.pkl")),
    *sorted((ROOT / "training").glob("pretrained*/model.zip")),
    *sorted((ROOT / "tests" / "fixtures").rglob("*.pkl")),
    *sorted((ROOT / "tests" / "fixtures").rglob("*.zip")),
]


def pickles_of(path: pathlib.Path) -> list[bytes]:
    """The pickles a saved file holds: the file itself, or each cloudpickled entry of an SB3 zip's ``data``."""
    if path.suffix != ".zip":
        return [path.read_bytes()]
    data = json.loads(zipfile.ZipFile(path).read("data"))
    return [base64.b64decode(v[":serialized:"]) for v in data.values() if isinstance(v, dict) and ":serialized:" in v]


def global_names(raw: bytes) -> set[tuple[str, str]]:
    """``(module, name)`` of every GLOBAL and STACK_GLOBAL of a pickle (through the memo)."""
    found, pushed, memo = set(), [], {}
    for op, arg, _ in pickletools.genops(raw):
        if op.name == "GLOBAL":
            found.add(tuple(arg.split(" ", 1)))
            pushed.append(None)
        elif op.name == "STACK_GLOBAL":
            found.add((pushed[-2], pushed[-1]))
            pushed.append(None)
        elif op.name == "MEMOIZE":
            memo[len(memo)] = pushed[-1]
        elif op.name in ("PUT", "BINPUT", "LONG_BINPUT"):
            memo[arg] = pushed[-1]
        elif op.name in ("GET", "BINGET", "LONG_BINGET"):
            pushed.append(memo[arg])
        else:
            pushed.append(arg if isinstance(arg, str) and "UNICODE" in op.name else None)
    return {(m, n) for m, n in found if isinstance(m, str) and isinstance(n, str)}


def training_names(path: pathlib.Path) -> set[tuple[str, str]]:
    names = set()
    for raw in pickles_of(path):
        names |= {(m, n) for m, n in global_names(raw) if m == "training" or m.startswith("training.")}
    return names


def test_the_scan_finds_the_names_a_pickle_holds():
    # the reader itself, on a pickle made here: protocol 4 (STACK_GLOBAL) and protocol 0 (GLOBAL)
    from training.sb3.setup import LinearSchedule

    for protocol in (0, 4):
        assert ("training.sb3.setup", "LinearSchedule") in global_names(pickle.dumps(LinearSchedule(0.1), protocol))


def test_the_shipped_set_policy_names_the_paths_that_are_kept():
    # what the shipped model records (retrained after the split): the set extractor, the schedule and (the gated
    # policy, --set-gate) its policy class by today's paths
    assert training_names(ROOT / "training" / "pretrained_set" / "model.zip") == {
        ("training.sb3.set_policy", "SetFeaturesExtractor"),
        ("training.sb3.setup", "LinearSchedule"),
        ("training.sb3.gate", "GatedSetPolicy"),
    }


@pytest.mark.parametrize("path", SAVED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_training_name_a_saved_file_pickles_imports(path):
    require("stable_baselines3")
    for module, name in sorted(training_names(path)):
        imported = importlib.import_module(module)
        assert hasattr(imported, name), f"{path} pickles {module}.{name}, which {module} no longer defines"


def test_the_shipped_set_policy_unpickles_to_todays_classes():
    require("stable_baselines3")
    from training.sb3.set_policy import SetFeaturesExtractor
    from training.sb3.setup import LinearSchedule

    data = json.loads(zipfile.ZipFile(ROOT / "training" / "pretrained_set" / "model.zip").read("data"))
    kwargs = pickle.loads(base64.b64decode(data["policy_kwargs"][":serialized:"]))  # trusted: the shipped file
    assert kwargs["features_extractor_class"] is SetFeaturesExtractor
    assert isinstance(pickle.loads(base64.b64decode(data["learning_rate"][":serialized:"])), LinearSchedule)
    schedule = pickle.loads(base64.b64decode(data["lr_schedule"][":serialized:"]))  # SB3's wrapper around it
    recorded = json.loads((ROOT / "training" / "pretrained_set" / "config.json").read_text())["args"]["learning_rate"]
    assert isinstance(schedule.value_schedule, LinearSchedule) and schedule(1.0) == recorded  # the run's record
