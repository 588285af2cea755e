"""SB3 checkpoints of a run directory: save one on SIGINT, find the newest complete one, load it for --resume.

A checkpoint is ``checkpoints/model_<T>_steps.zip`` plus, when the run normalises
observations, its VecNormalize statistics (``vecnormalize.json``; SB3's pickle for older
runs). A truncated zip or one without its statistics is skipped, with a note. Loading
unpickles nothing it can avoid: the model's pickled entries are rebuilt from the arguments
(``training.sb3.files.load_model``).
"""

from __future__ import annotations

from pathlib import Path

from ..core.sigint import sigint_deferred
from .setup import algo_kwargs, policy_class
from .train_args import TrainArgs, TrainError


def save_statistics(model, path_zip: Path, run_dir: Path) -> None:
    """The VecNormalize statistics that belong to ``path_zip``: SB3's pickle and the JSON ``load_policy`` reads."""
    from .files import save_normalizer
    from .policy import normalization_path

    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(normalization_path(path_zip, run_dir)))
        save_normalizer(normalizer, normalization_path(path_zip, run_dir, ".json"))


def save_interrupt_checkpoint(model, out: Path, normalize: bool) -> Path:
    """A checkpoint named like CheckpointCallback's, so that --resume finds it."""
    from .policy import CHECKPOINT_DIR

    directory = out / CHECKPOINT_DIR
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"model_{model.num_timesteps}_steps.zip"
    with sigint_deferred():
        model.save(path)
        if normalize:
            save_statistics(model, path, out)
    return path


def checkpoint_problem(path: Path, out: Path, normalize: bool) -> str | None:
    """Why checkpoint ``path`` cannot be resumed (truncated zip, missing or damaged statistics), or None."""
    from .files import RunFileError, pickle_complete, read_normalizer, zip_complete
    from .policy import normalization_path

    reason = zip_complete(path)
    if reason or not normalize:
        return reason
    json_path, pkl_path = normalization_path(path, out, ".json"), normalization_path(path, out)
    if json_path.is_file():
        try:
            read_normalizer(json_path)
        except RunFileError as exc:
            return str(exc)
        return None
    if pkl_path.is_file():
        return pickle_complete(pkl_path)
    return f"its VecNormalize statistics ({json_path.name} or {pkl_path.name}) are missing"


def latest_checkpoint(out: Path, normalize: bool = False) -> tuple[Path, int, list[str]]:
    """The newest complete checkpoint: (zip, timesteps, notes on the newer ones it skipped)."""
    from .policy import CHECKPOINT_DIR, CHECKPOINT_RE

    found = []
    for p in (out / CHECKPOINT_DIR).glob("model_*_steps.zip"):
        match = CHECKPOINT_RE.match(p.name)
        if match:
            found.append((int(match.group(1)), p))
    if not found:
        raise TrainError(f"--resume: no checkpoint in {out / CHECKPOINT_DIR} (model_<T>_steps.zip)")
    skipped = []
    for steps, path in sorted(found, reverse=True):
        reason = checkpoint_problem(path, out, normalize)
        if reason is None:
            return path, steps, skipped
        skipped.append(f"{path.name} ({reason})")
    raise TrainError(f"--resume: no complete checkpoint in {out / CHECKPOINT_DIR}: " + "; ".join(skipped))


def load_checkpoint(algo_cls, args: TrainArgs, checkpoint: Path, venv, out: Path):
    """The model of ``checkpoint`` around ``venv``, its pickled entries rebuilt from ``args`` (none unpickled)."""
    from .files import RunFileError, load_model

    kwargs = algo_kwargs(args)
    chosen = policy_class(args)
    replacements = {
        "policy_class": algo_cls.policy_aliases[chosen] if isinstance(chosen, str) else chosen,
        "observation_space": venv.observation_space,
        "action_space": venv.action_space,
        "learning_rate": kwargs["learning_rate"],
        "lr_schedule": kwargs["learning_rate"],  # replaced by SB3 from learning_rate
        "clip_range": args.clip_range,
        "train_freq": args.train_freq,
    }
    if args.policy == "set":  # SB3 pickles the extractor's class in policy_kwargs: rebuilt instead
        replacements["policy_kwargs"] = kwargs["policy_kwargs"]
    try:
        return load_model(algo_cls, checkpoint, replacements, device="cpu", env=venv, tensorboard_log=str(out / "tb"))
    except RunFileError as exc:
        raise TrainError(f"--resume: {exc}") from None


def load_statistics(checkpoint: Path, out: Path, venv):
    """VecNormalize around ``venv`` with the checkpoint's statistics (the JSON; SB3's pickle for older runs)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from .files import RunFileError, load_vec_normalize
    from .policy import normalization_path

    json_path = normalization_path(checkpoint, out, ".json")
    try:
        if json_path.is_file():
            return load_vec_normalize(json_path, venv)
    except RunFileError as exc:
        raise TrainError(f"--resume: {exc}") from None
    norm_path = normalization_path(checkpoint, out)
    if not norm_path.is_file():
        raise TrainError(f"--resume: {json_path} is missing (the run normalises observations)")
    return VecNormalize.load(str(norm_path), venv)
