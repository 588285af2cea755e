"""PPO with a behaviour-cloning term in its loss (``training.train --bc-weight W_BC``): ``BCPPO``.

Each minibatch's loss is PPO's (clipped surrogate + ``ent_coef`` x entropy term + ``vf_coef`` x value
loss) plus ``W_BC`` x the mean squared error between the policy's deterministic action (the Gaussian
mean) and the expert's action on the minibatch's observations:

    loss = L_PPO + W_BC * mean_{rows, components} (mu(o) - a_expert(o))^2

The expert is decentralised (a bar's action is a function of its own observation row), so the
rollout's observations are labelled on the fly, minibatch by minibatch, by ``ExpertLabeller`` (the
scenario's expert, ``baselines.experts.make_expert``, on an env built from the run's config). The
observations must be the env's own (a set policy's, or ``--no-normalize``): VecNormalize's running
statistics would have to be undone first. ``W_BC = 0`` runs PPO's update unchanged (bit for bit: no
extra forward pass, no extra random draw). ``train/bc_loss`` (the minibatches' mean MSE) is logged
to TensorBoard beside PPO's losses.

``minibatch_loss`` is PPO 2.x's loss of one minibatch (``stable_baselines3.PPO.train``), factored out
so that ``train`` and the tests compute it in one place.
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

#: The attribute that holds the labeller: rebuilt from the run's config, never saved into model.zip.
LABELLER = "bc_labeller"


class ExpertLabeller:
    """The scenario's expert as a function of stacked observations: ``labeller(obs (B, size)) -> (B, action)``."""

    def __init__(self, config):
        from barswarm_env import barswarm_v0
        from baselines.experts import make_expert

        self.env = barswarm_v0.parallel_env(config=config)
        self.expert = make_expert(self.env)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[1] != self.env.unwrapped.obs_layout.size:
            raise ValueError(
                f"observations of shape {obs.shape} are invalid: need (rows, {self.env.unwrapped.obs_layout.size})"
            )
        actions = self.expert(dict(enumerate(obs)))
        return np.stack([actions[k] for k in range(len(obs))]).astype(np.float32)


def bc_term(policy, observations: th.Tensor, labels: th.Tensor) -> th.Tensor:
    """Mean squared error between the policy's deterministic action (differentiable) and ``labels``."""
    mean = policy.get_distribution(observations).distribution.mean
    return ((mean - labels) ** 2).mean()


class BCPPO(PPO):
    """``PPO`` whose loss adds ``bc_weight`` x ``bc_term`` against ``bc_labeller``'s labels (see the module)."""

    bc_weight: float = 0.0

    def __init__(self, *args, bc_weight: float = 0.0, bc_labeller=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.set_bc(bc_weight, bc_labeller)

    def set_bc(self, bc_weight: float, labeller) -> None:
        """Set the BC weight and the labeller (a loaded checkpoint gets them here: the labeller is not saved)."""
        if isinstance(bc_weight, bool) or not isinstance(bc_weight, (int, float)) or not np.isfinite(bc_weight):
            raise ValueError(f"bc_weight={bc_weight!r} is invalid: must be a finite number >= 0")
        if bc_weight < 0:
            raise ValueError(f"bc_weight={bc_weight!r} is invalid: must be >= 0 (0: plain PPO)")
        if bc_weight > 0 and not callable(labeller):
            raise TypeError(f"bc_labeller={labeller!r} is invalid: bc_weight > 0 needs a callable obs -> expert action")
        self.bc_weight = float(bc_weight)
        setattr(self, LABELLER, labeller)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), LABELLER]

    def labels(self, observations: th.Tensor) -> th.Tensor:
        """The expert's actions on a minibatch's observations."""
        labelled = getattr(self, LABELLER)(observations.detach().cpu().numpy())
        return th.as_tensor(labelled, device=observations.device)

    def minibatch_loss(self, rollout_data, clip_range: float, clip_range_vf: float | None) -> tuple[th.Tensor, dict]:
        """(loss, its parts) of one minibatch: PPO's, plus ``bc_weight`` x ``bc_term`` when ``bc_weight`` > 0."""
        actions = rollout_data.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = rollout_data.actions.long().flatten()
        values, log_prob, entropy = self.policy.evaluate_actions(rollout_data.observations, actions)
        values = values.flatten()
        advantages = rollout_data.advantages
        if self.normalize_advantage and len(advantages) > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = th.exp(log_prob - rollout_data.old_log_prob)
        policy_loss_1 = advantages * ratio
        policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
        if clip_range_vf is None:
            values_pred = values
        else:
            change = th.clamp(values - rollout_data.old_values, -clip_range_vf, clip_range_vf)
            values_pred = rollout_data.old_values + change
        value_loss = F.mse_loss(rollout_data.returns, values_pred)
        entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        parts = {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy_loss": entropy_loss,
            "clip_fraction": th.mean((th.abs(ratio - 1) > clip_range).float()),
            "log_ratio": log_prob - rollout_data.old_log_prob,
        }
        if self.bc_weight > 0:
            bc = bc_term(self.policy, rollout_data.observations, self.labels(rollout_data.observations))
            loss = loss + self.bc_weight * bc
            parts["bc_loss"] = bc
        return loss, parts

    def train(self) -> None:
        """PPO's update (``stable_baselines3.PPO.train``) on ``minibatch_loss``; logs ``train/bc_loss`` too."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)
        logs = {name: [] for name in ("entropy_loss", "policy_loss", "value_loss", "clip_fraction", "bc_loss")}
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                loss, parts = self.minibatch_loss(rollout_data, clip_range, clip_range_vf)
                for name in logs:
                    if name in parts:
                        logs[name].append(parts[name].item())
                with th.no_grad():
                    log_ratio = parts["log_ratio"]
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(logs["entropy_loss"]))
        self.logger.record("train/policy_gradient_loss", np.mean(logs["policy_loss"]))
        self.logger.record("train/value_loss", np.mean(logs["value_loss"]))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(logs["clip_fraction"]))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if logs["bc_loss"]:
            self.logger.record("train/bc_loss", np.mean(logs["bc_loss"]))
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
