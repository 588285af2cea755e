"""Evaluation during training: swarm metrics of deterministic episodes on held-out seeds.

``SwarmEvalCallback`` runs, every ``eval_freq`` timesteps (and at the start and the
end of training), ``n_episodes`` deterministic episodes of the current model through
the evaluation core (``baselines.evaluation``) from seeds ``eval_seed ... eval_seed + n - 1``
(held out: never used for training), logs the mean of every metric (the core's
statistic: over the episodes where it is finite, so ``time_to_aggregate`` is the mean
over those that aggregated) to TensorBoard (``eval/j_reduction``, ``eval/collisions``, ...)
and appends one row per evaluation to ``eval_history.csv``:
``timesteps, wall_time_s, <SUMMARY...>, aggregated_fraction`` (``wall_time_s`` counts
from the start of this ``learn`` call; ``aggregated_fraction`` is the mean of the
core's ``aggregated``).

``ShieldStatsCallback`` (runs with ``--shield``) logs, at the end of every rollout, the share of
agent-steps whose action the safety filter changed and the mean change per agent-step
(TensorBoard ``shield/intervention_rate``, ``shield/mean_change``; ``training.core.shield``), from
the counts the VecEnv keeps (``BarSwarmVecEnv.pop_shield_stats``).

``StatsCheckpointCallback`` is SB3's ``CheckpointCallback`` that also writes each
checkpoint's VecNormalize statistics as JSON (``model_vecnormalize_<T>_steps.json``,
``training.sb3.files``), which ``--resume`` and ``load_policy`` read instead of the pickle.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from baselines.evaluation import Entry, aggregate, evaluate
from baselines.evaluation.episode import SUMMARY
from baselines.evaluation.writers import append_csv

from ..core.sigint import sigint_deferred

HISTORY_NAME = "eval_history.csv"
HISTORY_FIELDS = ("timesteps", "wall_time_s", *SUMMARY, "aggregated_fraction")


class StopOnSigint(BaseCallback):
    """Raise ``KeyboardInterrupt`` at the first environment step after a SIGINT that ``request`` noted
    (``training.core.sigint.SigintRequest``): the run stops between two steps, never inside a finaliser."""

    def __init__(self, request):
        super().__init__()
        self.request = request

    def _on_step(self) -> bool:
        self.request.raise_if_requested()
        return True


class ModelPolicy:
    """The model being trained as a deterministic barswarm policy (with the live VecNormalize stats)."""

    def __init__(self, model):
        self.model = model

    def __call__(self, observations: dict) -> dict:
        agents = list(observations)
        obs = np.stack([observations[a] for a in agents]).astype(np.float32)
        normalizer = self.model.get_vec_normalize_env()
        if normalizer is not None:
            obs = normalizer.normalize_obs(obs)
        from .set_policy import predict_any_slots, uses_set_extractor

        if uses_set_extractor(self.model):  # any slot count (varied-size training pads to more slots)
            actions = predict_any_slots(self.model, obs)
        else:
            actions, _ = self.model.predict(obs, deterministic=True)
        return {a: actions[k].astype(np.float32) for k, a in enumerate(agents)}


def evaluate_model(model, config, seeds) -> dict[str, float]:
    """Mean of every metric of deterministic episodes of ``model`` on ``config`` from ``seeds`` (the core's mean).

    ``aggregated_fraction`` is the fraction of episodes that aggregated (the mean of ``aggregated``).
    """
    policy = ModelPolicy(model)
    episodes = evaluate([(config, [Entry("model", lambda env, seed: policy)])], seeds, keep_records=False)
    ((_, stats),) = aggregate([e.row for e in episodes]).items()
    out = {k: s["mean"] for k, s in stats.items()}
    out["aggregated_fraction"] = out.pop("aggregated")
    return out


class SwarmEvalCallback(BaseCallback):
    """Every ``eval_freq`` timesteps: swarm metrics on held-out seeds to TensorBoard and ``eval_history.csv``."""

    def __init__(self, config, out_dir: Path, eval_freq: int, n_episodes: int, eval_seed: int, verbose: int = 0):
        super().__init__(verbose)
        self.config = config
        self.history = Path(out_dir) / HISTORY_NAME
        self.eval_freq = int(eval_freq)
        self.seeds = list(range(eval_seed, eval_seed + n_episodes))
        self._next = 0
        self._start = time.perf_counter()
        self._last_eval = -1

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._next = self.num_timesteps
        self._evaluate()

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.num_timesteps >= self._next:
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        if self._last_eval != self.num_timesteps:
            self._evaluate()

    def _evaluate(self) -> None:
        metrics = evaluate_model(self.model, self.config, self.seeds)
        for key, value in metrics.items():
            if math.isfinite(value):
                self.logger.record(f"eval/{key}", value)
        self.logger.dump(self.num_timesteps)
        wall = time.perf_counter() - self._start
        append_csv(
            self.history,
            HISTORY_FIELDS,
            [self.num_timesteps, round(wall, 2), *(metrics[k] for k in HISTORY_FIELDS[2:])],
        )
        if self.verbose:
            print(
                f"eval @ {self.num_timesteps}: J reduction {metrics['j_reduction']:.3f}, collisions "
                f"{metrics['collisions']:.2f}, final diameter {metrics['final_diameter']:.2f} m"
            )
        self._last_eval = self.num_timesteps
        if self.eval_freq > 0:
            while self._next <= self.num_timesteps:
                self._next += self.eval_freq


class ShieldStatsCallback(BaseCallback):
    """Per rollout: the safety filter's intervention rate and mean change, to ``shield/*``."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        venv = self.training_env.unwrapped
        for key, value in venv.pop_shield_stats().items():
            if math.isfinite(value):
                self.logger.record(f"shield/{key}", value)


class StatsCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` (model zip + VecNormalize pickle) plus the statistics as JSON."""

    def _on_step(self) -> bool:
        from .files import save_normalizer

        with sigint_deferred():  # a Ctrl-C during the write is raised after it, as KeyboardInterrupt
            result = super()._on_step()
            normalizer = self.model.get_vec_normalize_env()
            if self.n_calls % self.save_freq == 0 and self.save_vecnormalize and normalizer is not None:
                save_normalizer(normalizer, Path(self._checkpoint_path("vecnormalize_", extension="json")))
        return result
