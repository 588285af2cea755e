"""``--init-from RUN``: start RL from the policy weights of an earlier SB3 run (e.g. ``training/pretrained_set``).

``check_init_from`` refuses, before anything is written, a run that is not an SB3 run or whose
policy is not the one this run builds (``--policy``, and for the set policy its encoder widths,
pools and pair features); ``load_init_weights`` copies the run's policy parameters (actor and
critic) into the new model (``load_policy``: nothing is unpickled); the exploration std starts
at ``--log-std-init`` (a behaviour-cloned policy's log std was never trained: BC fits the mean). The set policy's
parameters do not depend on the number of neighbour slots, so a set run trained at other sizes
starts a run at any size. The optimiser, the normalisation statistics and the seeds start afresh.
"""

from __future__ import annotations

from pathlib import Path

#: The policy parameter that is not copied: the Gaussian's log std (it starts at ``--log-std-init``).
EXPLORATION = "log_std"


def _source_record(path) -> dict:
    from .policy import read_run_config, resolve_model

    run_dir, _ = resolve_model(path)
    return read_run_config(run_dir / "config.json")


def check_init_from(path: str, policy: str, set_record: dict, net_arch: list[int], obs_size: int) -> None:
    """``ValueError`` (one line) unless ``path`` is an SB3 run whose policy is the one this run builds.

    Compared: the policy record (kind; the set policy's own-block size, encoder, pools, pair
    features, gate, near slots), the hidden layers (``--net-arch``) and, for an MLP, the observation size.
    """
    try:
        record = _source_record(path)
    except (OSError, ValueError) as exc:
        raise ValueError(f"--init-from {path}: {exc}") from None
    if record.get("library") is not None:
        raise ValueError(f"--init-from {path} is a {record['library']} run: give an SB3 run of training.train")
    theirs = record.get("policy", {"kind": "mlp"})
    keys = ("kind", "own_size", "embed", "pooling", "pair_features", "gate", "near_slots")
    differ = [k for k in keys if theirs.get(k) != set_record.get(k)]
    if differ:
        mine = {k: set_record.get(k) for k in differ}
        raise ValueError(
            f"--init-from {path}: its policy {({k: theirs.get(k) for k in differ})} is not the one of this run "
            f"{mine} (--policy {policy}, --set-embed, --set-pool, --set-pair, --set-gate, --set-near-slots)"
        )
    theirs_arch = record.get("hyperparameters", {}).get("policy_kwargs", {}).get("net_arch")
    if theirs_arch != list(net_arch):
        raise ValueError(f"--init-from {path}: its --net-arch is {theirs_arch}, this run's {list(net_arch)}")
    size = record.get("observation", {}).get("size")
    if theirs.get("kind", "mlp") == "mlp" and size != obs_size:
        raise ValueError(f"--init-from {path}: its MLP reads observations of size {size}, this env gives {obs_size}")


def load_init_weights(model, path: str) -> None:
    """Copy the policy parameters of the run at ``path`` into ``model`` (same architecture, checked)."""
    from .policy import load_policy

    source = load_policy(Path(path)).model.policy.state_dict()
    source.pop(EXPLORATION, None)
    missing, unexpected = model.policy.load_state_dict(source, strict=False)
    missing = [k for k in missing if k != EXPLORATION]
    if missing or unexpected:
        raise ValueError(f"--init-from {path}: parameters differ (missing {missing}, unexpected {unexpected})")
