"""A copy of a training run whose ``config.json`` ``policy`` record lost some keys, and the refusal to load it.

The set policy's options (the gate, pair features, near slots) are recorded twice: in ``config.json`` and in
SB3's ``model.zip``. A record that drops one of them must not load as another network.
"""

from __future__ import annotations

import json
import shutil

import pytest


def assert_a_record_without_is_refused(run, tmp_path, keys, match: str) -> None:
    """``load_policy`` of a copy of ``run`` whose ``config.json`` ``policy`` lacks ``keys`` raises a one-line
    ``ValueError`` matching ``match``."""
    from training import load_policy

    tampered = tmp_path / "run"
    shutil.copytree(run, tampered)
    cfg = json.loads((tampered / "config.json").read_text())
    for key in keys:
        del cfg["policy"][key]
    (tampered / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=match) as info:
        load_policy(tampered)
    assert "\n" not in str(info.value)
