"""A trained SB3 model as a barswarm policy: ``policy(observations) -> actions``, like ``SwarmLawPolicy``.

``load_policy(path, env=None)`` takes a run directory (holding ``model.zip`` and
``config.json``, as ``training.train`` writes them) or the ``model.zip`` path itself
(or a checkpoint ``.zip``, whose run directory is the parent of ``checkpoints/``).
It applies the saved ``VecNormalize`` observation statistics, if the run used
them, and acts deterministically (the Gaussian mean for PPO, clipped to the action
box; the squashed mean for SAC). With ``env`` it refuses, in one line, an env whose
observation layout does not fit the model.

Trust: SB3's own ``PPO.load`` and ``VecNormalize.load`` unpickle parts of ``model.zip``
and all of ``vecnormalize.pkl``, and unpickling runs any code a crafted file carries.
``load_policy`` avoids that where the formats allow (``training.sb3.files``): it
replaces every pickled entry of ``model.zip`` by objects rebuilt from ``config.json``
(the weights are tensors, loaded with ``weights_only``) and reads the observation
statistics from ``vecnormalize.json``. Only a run without ``vecnormalize.json``
(written before it existed) still unpickles ``vecnormalize.pkl``. Load only files
you trust all the same: ``config.json`` decides what is built.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..core.layout import LayoutChecked, LayoutMismatchError
from ..core.run_dir import CONFIG_NAME, read_json_object, require_keys

MODEL_NAME = "model.zip"
NORMALIZE_NAME = "vecnormalize.pkl"
#: The same statistics as JSON (``training.sb3.files``): what ``load_policy`` reads.
NORMALIZE_JSON = "vecnormalize.json"
#: What ``load_policy`` needs from a run's config.json.
RUN_CONFIG_KEYS = ("algo", "env", "observation.size", "observation.n_slots")
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_RE = re.compile(r"^model_(\d+)_steps\.zip$")


def resolve_model(path) -> tuple[Path, Path]:
    """``(run_dir, model_zip)`` for a run directory, its ``model.zip`` or a checkpoint zip."""
    path = Path(path)
    if path.is_dir():
        run_dir, model = path, path / MODEL_NAME
    else:
        model = path if path.suffix == ".zip" else path.with_suffix(".zip")
        run_dir = model.parent.parent if model.parent.name == CHECKPOINT_DIR else model.parent
    if not model.is_file():
        raise FileNotFoundError(f"no trained model at {model} (expected a run directory with {MODEL_NAME})")
    if not (run_dir / CONFIG_NAME).is_file():
        raise FileNotFoundError(f"no {CONFIG_NAME} beside {model} (looked in {run_dir}): cannot rebuild its env")
    return run_dir, model


def read_run_config(path) -> dict:
    """The ``config.json`` of a run (directory, model.zip, or the json itself); ``ValueError`` if damaged."""
    path = Path(path)
    if path.name != CONFIG_NAME:
        path = resolve_model(path)[0] / CONFIG_NAME
    config = read_json_object(path, "run config")
    require_keys(config, RUN_CONFIG_KEYS, path, "run config")
    return config


def normalization_path(model: Path, run_dir: Path, suffix: str = ".pkl") -> Path:
    """The VecNormalize statistics that belong to ``model`` (final model or checkpoint): ``.pkl`` or ``.json``."""
    match = CHECKPOINT_RE.match(model.name)
    if match:
        return model.parent / f"model_vecnormalize_{match.group(1)}_steps{suffix}"
    return run_dir / (NORMALIZE_JSON if suffix == ".json" else NORMALIZE_NAME)


class LearnedPolicy(LayoutChecked):
    """Deterministic actions of an SB3 model for a dict of barswarm observations.

    A set policy reads at most the run's recorded ``observation.n_slots`` neighbour slots, the nearest
    (``training.sb3.slot_limit``; ``max_slots``), unless ``all_slots``.
    """

    def __init__(self, model, run_config: dict, obs_normalizer=None, name: str = "learned", all_slots: bool = False):
        check_all_slots(all_slots)
        self.model = model
        self.obs_normalizer = obs_normalizer
        self.any_slots = policy_kind(run_config) == "set"
        self._set_layout(run_config, model.observation_space.shape[0], name)
        #: The most slots a set policy reads (None: all, or not a set policy).
        self.max_slots = self.n_slots if self.any_slots and not all_slots else None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n, 3)`` float32 in [-1, 1] for stacked raw observations ``(n, obs_size)``.

        A set policy takes observations with any number of neighbour slots; beyond ``max_slots`` it
        reads the nearest ``max_slots``.
        """
        obs = np.asarray(obs, dtype=np.float32)
        if self.max_slots is not None:
            from .slot_limit import extractor_widths, nearest_slots

            obs = nearest_slots(obs, *extractor_widths(self.model), self.max_slots)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs).astype(np.float32)
        if self.any_slots:
            from .set_policy import predict_any_slots

            return predict_any_slots(self.model, obs)
        actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions, dtype=np.float32)


def check_all_slots(all_slots) -> None:
    """``TypeError`` unless ``all_slots`` is a bool."""
    if not isinstance(all_slots, bool):
        raise TypeError(f"all_slots={all_slots!r} is invalid: True or False")


#: ``config.json``'s ``policy.kind``: SB3's MlpPolicy over the whole observation, or the set extractor.
POLICY_KINDS = ("mlp", "set")


def policy_kind(run_config: dict) -> str:
    """``"mlp"`` (also for runs from before the field existed) or ``"set"``; ``ValueError`` for anything else."""
    kind = run_config.get("policy", {}).get("kind", "mlp")
    if kind not in POLICY_KINDS:
        raise ValueError(f"run config: policy.kind {kind!r} is unknown: expected one of {', '.join(POLICY_KINDS)}")
    return kind


def rebuilt_policy_kwargs(run_config: dict) -> dict:
    """The SB3 ``policy_kwargs`` of a set-policy run, rebuilt from config.json (never unpickled)."""
    from .set_policy import DEFAULT_POOLING, set_policy_kwargs

    record = run_config["policy"]
    hyper = run_config.get("hyperparameters", {}).get("policy_kwargs", {})
    kwargs = {k: hyper[k] for k in ("net_arch", "log_std_init") if k in hyper}
    pooling = record.get("pooling", DEFAULT_POOLING)  # a record that names no pooling pooled mean and max
    pair = (record.get("pair_features", []), record.get("contact_radius"))  # a record without: no pair features
    blocks = list(run_config.get("observation", {}).get("scenario_blocks", {}).items())  # the orchard's, in order
    near = record.get("near_slots")  # a record without: every slot through the encoder
    kwargs.update(set_policy_kwargs(int(record["own_size"]), record["embed"], pooling, *pair, blocks, near))
    if "gate" in record:  # --set-gate (training.sb3.gate); a record without: no gate
        from .gate import check_gate_record

        kwargs["gate"] = check_gate_record(record["gate"])
    return kwargs


def recorded_policy_class(algo_cls, run_config: dict):
    """The SB3 policy class of a run: ``GatedSetPolicy`` when its ``policy`` record has a gate, else the MLP alias."""
    if "gate" not in run_config.get("policy", {}):
        return algo_cls.policy_aliases["MlpPolicy"]
    from .gate import GatedSetPolicy

    return GatedSetPolicy


def check_recorded_extractor(run_config: dict, data: dict, model_path: Path) -> None:
    """The set extractor config.json rebuilds must be the one ``model.zip`` records (read as JSON, never unpickled).

    SB3 writes a readable copy of ``policy_kwargs`` beside its pickle: the extractor's
    ``own_size``, ``embed``, ``pooling`` and pair features there must equal config.json's ``policy`` (a
    reordered pooling loads the same weights into other meanings).
    """
    rebuilt_kwargs = rebuilt_policy_kwargs(run_config)
    rebuilt = rebuilt_kwargs["features_extractor_kwargs"]
    stored = data.get("policy_kwargs", {})
    stored_gate = stored.get("gate") if isinstance(stored, dict) else None
    if stored_gate != rebuilt_kwargs.get("gate"):  # a record that drops (or changes) the model's gate
        raise ValueError(
            f"{model_path.parent / CONFIG_NAME} does not match {model_path}: policy gate "
            f"{rebuilt_kwargs.get('gate')!r} in config.json, {stored_gate!r} in the model"
        )
    stored = stored.get("features_extractor_kwargs") if isinstance(stored, dict) else None
    if not isinstance(stored, dict):
        raise ValueError(f"{model_path} records no set extractor, but its config.json names policy.kind 'set'")
    from .set_policy import DEFAULT_EMBED, DEFAULT_POOLING

    defaults = {"embed": list(DEFAULT_EMBED), "pooling": list(DEFAULT_POOLING)}  # what an older extractor used
    stored = {**defaults, **stored}
    optional = ("pair_features", "contact_radius", "scenario_blocks", "near_slots")
    keys = [*rebuilt, *(k for k in optional if k in stored and k not in rebuilt)]
    differ = [k for k in keys if stored.get(k) != rebuilt.get(k)]
    if differ:
        raise ValueError(
            f"{model_path.parent / CONFIG_NAME} does not match {model_path}: "
            + "; ".join(f"policy {k} {rebuilt.get(k)!r} in config.json, {stored.get(k)!r} in the model" for k in differ)
        )


def check_recorded_algo(algo_cls, data: dict, model_path: Path, run_config: dict | None = None) -> None:
    """config.json's ``algo`` must be the algorithm whose policy ``model.zip`` holds (read as JSON, never unpickled)."""
    expected = recorded_policy_class(algo_cls, run_config or {}).__module__
    stored = data.get("policy_class", {})
    module = stored.get("__module__") if isinstance(stored, dict) else None
    if module != expected:
        raise ValueError(
            f"{model_path.parent / CONFIG_NAME} names algo {algo_cls.__name__.lower()!r} but {model_path} holds a "
            f"policy from {module!r}, not {expected!r}: the record does not belong to this model"
        )


def check_slot_count(run_config: dict, path: Path) -> int:
    """The recorded slot count of a set-policy run: an int from 1 to the largest trained swarm's N - 1."""
    n_slots = run_config["observation"]["n_slots"]
    env = run_config.get("env", {})
    largest = max([int(env.get("n_bars", 2)), *[int(n) for n in run_config.get("sizes") or []]])
    if isinstance(n_slots, bool) or not isinstance(n_slots, int) or not 1 <= n_slots <= largest - 1:
        raise ValueError(
            f"run config: {path} records observation.n_slots={n_slots!r}: must be an int from 1 to the largest "
            f"trained swarm's N - 1 = {largest - 1} (env n_bars and sizes)"
        )
    return n_slots


def set_policy_spaces(run_config: dict, path: Path):
    """(observation space with the recorded slot count, action space) for a set-policy run."""
    from barswarm_env import barswarm_v0, make_config
    from barswarm_env.observations import ObservationLayout

    n_slots = check_slot_count(run_config, path)
    try:
        env = barswarm_v0.parallel_env(config=make_config(**run_config["env"]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"run config: {path} has an invalid env: {exc}") from None
    base = env.unwrapped
    layout = ObservationLayout(n_slots, base.obs_layout.body_fields)
    act_space, full = env.action_space(env.possible_agents[0]), env.observation_space(env.possible_agents[0])
    env.close()
    tail = full.shape[0] - base.obs_layout.size  # the scenario's blocks after the slots (the orchard's)
    if layout.size + tail != run_config["observation"]["size"]:
        raise LayoutMismatchError(
            f"{path}: {layout.n_slots} slots and {tail} of scenario blocks give observations of size "
            f"{layout.size + tail} but it records size {run_config['observation']['size']}"
        )
    slots = layout.space()
    if not tail:
        return slots, act_space
    from gymnasium import spaces

    start = full.shape[0] - tail
    low, high = (np.concatenate((a, b[start:])) for a, b in ((slots.low, full.low), (slots.high, full.high)))
    return spaces.Box(low, high, dtype=slots.dtype), act_space


def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if name not in classes:
        raise ValueError(f"config.json names algo {name!r}: expected one of {', '.join(classes)}")
    return classes[name]


def _zero(_progress_remaining: float) -> float:
    return 0.0


def load_normalizer(model_path: Path, run_dir: Path, obs_size: int):
    """The observation statistics of ``model_path``: from the JSON when present, else SB3's pickle (trusted only)."""
    from .files import ObsNormalizer, load_pickled_normalizer, read_normalizer

    json_path = normalization_path(model_path, run_dir, ".json")
    if json_path.is_file():
        return ObsNormalizer(read_normalizer(json_path, obs_size))
    pkl_path = normalization_path(model_path, run_dir)
    if not pkl_path.is_file():
        raise FileNotFoundError(
            f"{model_path} was trained with observation normalisation but {json_path} and {pkl_path} are missing"
        )
    return load_pickled_normalizer(pkl_path)


def run_spaces(run_config: dict, path: Path):
    """(observation space, action space) of the env in a run's config.json, checked against its record."""
    from barswarm_env import barswarm_v0, make_config

    try:
        env = barswarm_v0.parallel_env(config=make_config(**run_config["env"]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"run config: {path} has an invalid env: {exc}") from None
    agent = env.possible_agents[0]
    obs_space, act_space = env.observation_space(agent), env.action_space(agent)
    env.close()
    expected = run_config["observation"]["size"]
    if obs_space.shape != (expected,):
        raise LayoutMismatchError(
            f"{path}: its env gives observations of shape {obs_space.shape} but it records size {expected}"
        )
    return obs_space, act_space


def load_policy(path, env=None, device: str = "cpu", all_slots: bool = False) -> LearnedPolicy:
    """Load a trained model as a policy; with ``env``, refuse it if the observation layout does not fit.

    Load only files you trust. SB3 model files are pickle-based: ``model.zip`` carries
    cloudpickled objects and ``vecnormalize.pkl`` is a pickle, and unpickling runs any
    code a crafted file holds. This function unpickles neither when it can help it:
    every pickled entry of ``model.zip`` is replaced by objects rebuilt from
    ``config.json`` (an unknown one is refused), the weights are loaded by torch with
    ``weights_only=True``, and the observation statistics come from ``vecnormalize.json``.
    Only for a run without ``vecnormalize.json`` (from before it was written) does it
    fall back to unpickling ``vecnormalize.pkl``.

    A damaged or incomplete ``model.zip``, ``config.json`` or statistics file raises a
    one-line ``ValueError``; a missing one ``FileNotFoundError``.

    A set policy reads at most as many neighbour slots as it was trained on (the run's
    ``observation.n_slots``), the nearest ones (``training.sb3.slot_limit``); ``all_slots=True``
    gives it every slot of the observation.
    """
    from .files import load_model, read_model_data

    check_all_slots(all_slots)  # before anything is read
    run_dir, model_path = resolve_model(path)
    run_config = read_run_config(run_dir / CONFIG_NAME)
    algo_cls = _algo_class(run_config["algo"])
    is_set = policy_kind(run_config) == "set"
    data = read_model_data(model_path)  # the readable JSON part only: nothing is unpickled
    if is_set:  # first: a record that drops the model's gate is named as such
        check_recorded_extractor(run_config, data, model_path)
    check_recorded_algo(algo_cls, data, model_path, run_config)
    spaces_of = set_policy_spaces if is_set else run_spaces
    obs_space, act_space = spaces_of(run_config, run_dir / CONFIG_NAME)
    # schedules are only needed to continue training: inference gets constant zeros
    inference_only = {
        "policy_class": recorded_policy_class(algo_cls, run_config),
        "observation_space": obs_space,
        "action_space": act_space,
        "learning_rate": 0.0,
        "lr_schedule": _zero,
        "clip_range": _zero,
        "train_freq": 1,
    }
    if is_set:
        inference_only["policy_kwargs"] = rebuilt_policy_kwargs(run_config)
    model = load_model(algo_cls, model_path, inference_only, device=device)
    normalizer = None
    if run_config.get("normalize_obs"):
        normalizer = load_normalizer(model_path, run_dir, obs_space.shape[0])
    policy = LearnedPolicy(model, run_config, normalizer, name=str(path), all_slots=all_slots)
    if env is not None:
        policy.check_env(env)
    return policy
