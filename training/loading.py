"""``training.load_policy``: a trained model of any of the trainers as ``policy(observations) -> actions``.

Dispatches on what the path holds (an RLlib run or checkpoint, a BenchMARL export, an SB3
run); torch, SB3 and Ray load only inside the call.
"""

from __future__ import annotations


def load_policy(path, env=None, device: str = "cpu", all_slots: bool = False):
    """A trained model (run directory or model.zip) as ``policy(observations) -> actions``.

    Deterministic, applies the run's saved observation normalisation; with ``env``,
    refuses an env whose observation layout does not fit. See ``training.sb3.policy``;
    an RLlib run or checkpoint goes to ``training.rllib.policy``, a BenchMARL export to
    ``training.benchmarl.policy``.

    Load only files you trust: SB3's model files are pickle-based, and unpickling runs
    any code a crafted file carries. For SB3 runs this function unpickles nothing it can
    avoid (``model.zip``'s pickled entries are rebuilt from ``config.json``, statistics
    come from ``vecnormalize.json``; see ``training.sb3.policy.load_policy``); RLlib
    checkpoints are read by Ray's own loaders; a BenchMARL export's ``policy.pt`` is a
    pickled torch module (``training.benchmarl.policy``).

    An SB3 set policy reads at most as many neighbour slots as it was trained on, the nearest
    (``training.sb3.slot_limit``); ``all_slots=True`` gives it every slot. RLlib and BenchMARL
    policies read the fixed slot count they were trained with either way.
    """
    from .sb3.policy import check_all_slots

    check_all_slots(all_slots)
    from .benchmarl.policy import is_benchmarl_run
    from .rllib.policy import is_rllib_checkpoint

    if is_rllib_checkpoint(path):
        from .rllib.policy import load_rllib_policy

        return load_rllib_policy(path, env=env)
    if is_benchmarl_run(path):
        from .benchmarl.policy import load_benchmarl_policy

        return load_benchmarl_policy(path, env=env, device=device)
    from .sb3.policy import load_policy as _load

    return _load(path, env=env, device=device, all_slots=all_slots)
