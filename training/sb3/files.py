"""Reading and writing SB3 run files without unpickling what they carry.

An SB3 ``model.zip`` holds the weights (``*.pth``, which SB3 2.x loads with
``torch.load(weights_only=True)``: tensors only) and a JSON ``data`` file in which
SB3 stores the objects JSON cannot hold (spaces, schedules, classes, buffers) as
base64 cloudpickles that ``PPO.load`` would unpickle, running any code they carry.
``load_model`` unpickles none of them: it hands SB3 a replacement for every pickled
entry (``custom_objects``: the spaces and schedules rebuilt from the run's own
settings) and refuses a pickled entry it does not know.

``VecNormalize`` statistics are written as JSON (``save_normalizer``: mean, variance
and count of the observation and return statistics, clip values, epsilon, gamma)
beside SB3's pickle, and read back from that JSON (``ObsNormalizer`` for inference,
``load_vec_normalize`` to continue training). A run without the JSON (written before
it existed) falls back to the pickle, which runs code: load only files you trust.

Damaged files are a one-line ``RunFileError`` (a ``ValueError``).
"""

from __future__ import annotations

import json
import pickle
import pickletools
import zipfile
from pathlib import Path

import numpy as np

NORMALIZER_FORMAT = "barswarm-vecnormalize-1"
#: The numbers of a ``vecnormalize.json`` and what each may be, finite in (low, high]: VecNormalize's clips and
#: epsilon are positive (a negative clip would flip every observation), its discount in (0, 1].
NORMALIZER_NUMBERS = {
    "clip_obs": (0.0, np.inf, "> 0"),
    "clip_reward": (0.0, np.inf, "> 0"),
    "epsilon": (0.0, np.inf, "> 0"),
    "gamma": (0.0, 1.0, "in (0, 1]"),
}
#: Pickled entries of a model's ``data`` that inference and resuming do without (SB3 rebuilds them).
NOT_NEEDED = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "rollout_buffer_class",
    "replay_buffer_class",
)


class RunFileError(ValueError):
    """A run file that is missing a part, truncated or otherwise damaged (one-line message)."""


# ---------------------------------------------------------------- model.zip
def read_model_data(path: Path) -> dict:
    """The JSON ``data`` of an SB3 ``model.zip``, after checking that the archive is whole (CRCs included)."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            missing = {"data", "policy.pth"} - names
            if missing:
                lacks = ", ".join(sorted(missing))
                raise RunFileError(f"{path} is truncated, damaged or not an SB3 model: it lacks {lacks}")
            bad = archive.testzip()
            if bad is not None:
                raise RunFileError(f"{path} is damaged: {bad} fails its CRC check")
            text = archive.read("data").decode()
    except zipfile.BadZipFile as exc:
        raise RunFileError(f"{path} is damaged or truncated (not a readable zip file: {exc})") from None
    except (OSError, EOFError, UnicodeDecodeError, zipfile.LargeZipFile) as exc:
        raise RunFileError(f"cannot read {path}: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RunFileError(f"{path} is damaged: its data is not JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise RunFileError(f"{path} is damaged: its data is not a JSON object")
    return data


def pickled_entries(data: dict) -> list[str]:
    """Entries of a model's ``data`` that SB3 stored as cloudpickles."""
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def load_model(algo_cls, path: Path, replacements: dict, device: str = "cpu", **kwargs):
    """``algo_cls.load(path)`` with every pickled entry replaced (``replacements``, or None for ``NOT_NEEDED``).

    ``replacements`` must hold the rest: ``policy_class``, ``observation_space``,
    ``action_space``, the schedules (``learning_rate``, ``lr_schedule``, PPO's ``clip_range``),
    SAC's ``train_freq``. An unknown pickled entry is refused rather than unpickled.
    """
    data = read_model_data(path)
    custom = {}
    for key in pickled_entries(data):
        if key in replacements:
            custom[key] = replacements[key]
        elif key in NOT_NEEDED:
            custom[key] = None
        else:
            raise RunFileError(f"{path} carries a pickled {key!r} that barswarm does not unpickle (it could run code)")
    for key in ("learning_rate", "lr_schedule", "clip_range", "train_freq"):
        if key in replacements and key in data:
            custom[key] = replacements[key]  # keep schedules consistent even when stored as plain numbers
    try:
        return algo_cls.load(path, device=device, custom_objects=custom, **kwargs)
    except (RuntimeError, KeyError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RunFileError(f"{path} cannot be loaded: {first}") from None


def zip_complete(path: Path) -> str | None:
    """Why ``path`` is not a whole SB3 model zip, or None when it is."""
    try:
        read_model_data(path)
    except RunFileError as exc:
        return str(exc)
    return None


# -------------------------------------------------------------- VecNormalize
def normalizer_record(vec_normalize) -> dict:
    """The statistics of a ``VecNormalize`` as JSON-ready numbers (floats round-trip exactly)."""

    def rms(r):
        return {"mean": np.asarray(r.mean).tolist(), "var": np.asarray(r.var).tolist(), "count": float(r.count)}

    if isinstance(vec_normalize.obs_rms, dict):
        raise TypeError("dict observation spaces are not supported")
    return {
        "format": NORMALIZER_FORMAT,
        "norm_obs": bool(vec_normalize.norm_obs),
        "norm_reward": bool(vec_normalize.norm_reward),
        "clip_obs": float(vec_normalize.clip_obs),
        "clip_reward": float(vec_normalize.clip_reward),
        "gamma": float(vec_normalize.gamma),
        "epsilon": float(vec_normalize.epsilon),
        "obs_rms": rms(vec_normalize.obs_rms),
        "ret_rms": rms(vec_normalize.ret_rms),
    }


def save_normalizer(vec_normalize, path: Path) -> Path:
    """Write ``vec_normalize``'s statistics to ``path`` (JSON, through a temporary file)."""
    from ..core.run_dir import write_json

    write_json(Path(path), normalizer_record(vec_normalize))
    return Path(path)


def read_normalizer(path: Path, obs_size: int | None = None) -> dict:
    """The checked JSON statistics at ``path``; damaged or inconsistent ones are a ``RunFileError``."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFileError(f"{path} is damaged or unreadable: {exc}") from None
    try:
        if not isinstance(record, dict):
            raise RunFileError(f"{path} is damaged: not a JSON object")
        if record["format"] != NORMALIZER_FORMAT:
            raise RunFileError(f"{path} has format {record['format']!r}, expected {NORMALIZER_FORMAT!r}")
        for key in ("norm_obs", "norm_reward"):
            if not isinstance(record[key], bool):
                raise RunFileError(f"{path} is damaged: {key}={record[key]!r} must be true or false")
        for key, (low, high, allowed) in NORMALIZER_NUMBERS.items():
            value = record[key]
            number = not isinstance(value, bool) and isinstance(value, (int, float))
            if not (number and np.isfinite(value) and low < value <= high):
                raise RunFileError(f"{path} is damaged: {key}={value!r} must be a number {allowed}")
        for key in ("obs_rms", "ret_rms"):
            mean, var = np.asarray(record[key]["mean"], float), np.asarray(record[key]["var"], float)
            if mean.shape != var.shape or not (np.isfinite(mean).all() and np.isfinite(var).all()):
                raise RunFileError(f"{path} is damaged: {key} mean and var do not fit or are not finite")
            if (var < 0).any():
                raise RunFileError(f"{path} is damaged: {key} var holds {float(var.min())!r}: a variance is >= 0")
            count = float(record[key]["count"])
            if not (np.isfinite(count) and count >= 0):
                raise RunFileError(f"{path} is damaged: {key} count={count!r} must be a finite number >= 0")
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, RunFileError):
            raise
        raise RunFileError(f"{path} is incomplete or damaged ({type(exc).__name__}: {exc})") from None
    size = np.asarray(record["obs_rms"]["mean"]).shape
    if obs_size is not None and size != (obs_size,):
        raise RunFileError(f"{path} holds statistics of shape {size}, but observations have size {obs_size}")
    return record


class ObsNormalizer:
    """Observation normalisation from saved statistics: exactly ``VecNormalize.normalize_obs``."""

    def __init__(self, record: dict):
        self.norm_obs = bool(record["norm_obs"])
        self.mean = np.asarray(record["obs_rms"]["mean"], dtype=np.float64)
        self.var = np.asarray(record["obs_rms"]["var"], dtype=np.float64)
        self.epsilon = float(record["epsilon"])
        self.clip_obs = float(record["clip_obs"])

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if not self.norm_obs:
            return obs
        scaled = (obs - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)


def load_vec_normalize(path: Path, venv):
    """A ``VecNormalize`` around ``venv`` with the saved statistics (what ``VecNormalize.load`` restores)."""
    from stable_baselines3.common.vec_env import VecNormalize

    record = read_normalizer(path, venv.observation_space.shape[0])
    vn = VecNormalize(
        venv,
        norm_obs=record["norm_obs"],
        norm_reward=record["norm_reward"],
        clip_obs=record["clip_obs"],
        clip_reward=record["clip_reward"],
        gamma=record["gamma"],
        epsilon=record["epsilon"],
    )
    for key in ("obs_rms", "ret_rms"):
        rms = getattr(vn, key, None)
        if rms is None:  # VecNormalize(norm_obs=False) has no obs_rms: keep the saved (unused) one all the same
            from stable_baselines3.common.running_mean_std import RunningMeanStd

            rms = RunningMeanStd(shape=np.shape(record[key]["mean"]))
            setattr(vn, key, rms)
        rms.mean = np.asarray(record[key]["mean"], dtype=np.float64)
        rms.var = np.asarray(record[key]["var"], dtype=np.float64)
        rms.count = float(record[key]["count"])
    return vn


def pickle_complete(path: Path) -> str | None:
    """Why the pickle at ``path`` is not whole (scanned opcode by opcode, never unpickled), or None."""
    try:
        ops = list(pickletools.genops(Path(path).read_bytes()))
    except FileNotFoundError:
        return f"{path} is missing"
    except (OSError, ValueError) as exc:
        return f"{path} is truncated or damaged ({exc})"
    if not ops or ops[-1][0].name != "STOP":
        return f"{path} is truncated"
    return None


def load_pickled_normalizer(path: Path):
    """SB3's ``VecNormalize`` pickle (runs any code it carries: trusted files only), for ``normalize_obs``."""
    reason = pickle_complete(path)
    if reason:
        raise RunFileError(reason)
    try:
        with Path(path).open("rb") as fh:
            normalizer = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - whatever the pickle raises, report it in one line
        raise RunFileError(f"{path} cannot be unpickled: {type(exc).__name__}: {exc}") from None
    if not hasattr(normalizer, "normalize_obs"):
        raise RunFileError(f"{path} does not hold a VecNormalize")
    normalizer.training = False
    return normalizer
