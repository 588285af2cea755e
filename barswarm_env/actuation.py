"""Imperfect actuation: what the actuators make of the (validated, normalised) actions (delay, noise, slip).

``ActuationModel.apply`` turns one step's actions (N, action size), as the policy gave them,
into the actions the embodiment carries out, in this order:

1. command delay: the actions applied at step t are those given at step t - ``command_delay``;
   during the first ``command_delay`` steps of an episode every action is 0 (bars and robots
   are told to stand still);
2. multiplicative noise: every component times (1 + ``actuation_gain_noise`` * e), e ~ N(0, 1);
3. additive noise: plus ``actuation_noise`` * e, e ~ N(0, 1), on every component (the action is
   normalised: 1 is the full-scale command);
4. wheel slip (embodiments with wheeled carriers, ``Embodiment.slip_groups``; unicycles): each
   robot delivers a fraction 1 - s of its commanded linear and angular speed, s uniform in
   [0, ``wheel_slip``], drawn per robot and per step.

The embodiment then clips the result to [-1, 1] as it clips any action (a saturated actuator).
Random numbers come from the generator passed in (the env's ``np_random``), in the order above,
with fixed shapes, and nothing is drawn for a model that is off; with every field at its default
``active`` is False and the env never calls this module. Vectorised (no loop over bars).
"""

from __future__ import annotations

import numpy as np

#: Config fields of the actuation models (each "perfect" at its default).
ACTUATION_FIELDS = ("command_delay", "actuation_gain_noise", "actuation_noise", "wheel_slip")


class ActuationModel:
    """The config's actuation models for one env; ``begin`` at every reset, ``apply`` at every step."""

    def __init__(self, cfg, action_size: int, slip_groups: tuple[tuple[int, ...], ...]):
        self.n, self.size = cfg.n_bars, action_size
        self.delay = cfg.command_delay
        self.gain_sigma = cfg.actuation_gain_noise
        self.sigma = cfg.actuation_noise
        self.slip = cfg.wheel_slip
        # column -> robot of every action component a wheeled robot drives (-1: none)
        self._robot_of = np.full(action_size, -1, dtype=np.int64)
        for robot, columns in enumerate(slip_groups):
            self._robot_of[list(columns)] = robot
        self._robots = len(slip_groups)
        self.active = self.delay > 0 or max(self.gain_sigma, self.sigma, self.slip) > 0
        self._buffer = None
        self._t = 0

    def begin(self) -> None:
        """A new episode: the delay line holds zero actions."""
        if self.delay > 0:
            self._buffer = np.zeros((self.delay, self.n, self.size))
            self._t = 0

    def apply(self, act: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The actions (N, action size) to carry out this step, from the finite actions ``act`` given now."""
        out = act
        if self.delay > 0:
            slot = self._t % self.delay
            out = self._buffer[slot].copy()  # given delay steps ago (zeros at first)
            self._buffer[slot] = act
            self._t += 1
        if self.gain_sigma > 0:
            out = out * (1.0 + self.gain_sigma * rng.standard_normal(out.shape))
        if self.sigma > 0:
            out = out + self.sigma * rng.standard_normal(out.shape)
        if self.slip > 0:
            kept = 1.0 - self.slip * rng.random((self.n, self._robots))
            factor = np.where(self._robot_of >= 0, kept[:, np.maximum(self._robot_of, 0)], 1.0)
            out = out * factor
        return out
