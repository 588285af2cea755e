"""Imperfect sensing: what each bar's sensors make of its perfect observation (noise, drops, range, latency).

``SensingModel`` takes the env's perfect observations (N, size) float32 each step and returns
what the bars see, after, in this order:

1. additive Gaussian noise on every neighbour slot's relative position (``sensing_position_noise``
   m per axis) and relative orientation (``sensing_orientation_noise`` rad, on theta_j - theta_i,
   whose sin and cos are rewritten), and on the scenario's own block through its
   ``add_position_noise`` hook (the orchard: every trunk slot's relative position); each slot's
   distance is then recomputed exactly from its noisy relative pose (``geometry.segment_closest``
   for bars, the orchard's ``segment_disc_distance`` for trunks), so the distance field always
   agrees with the pose the bar sees;
2. additive Gaussian noise on the own velocity reading (``sensing_velocity_noise`` m/s on
   v_forward and v_side, ``sensing_turn_rate_noise`` rad/s on omega);
3. dropped neighbours: every neighbour slot is missing with probability ``sensing_drop_probability``,
   and with ``sensing_range`` > 0 every slot whose (noisy) distance exceeds it: a missing slot is all
   zeros with present = 0, like an empty slot (slots keep their places: a gap may come before a
   present slot);
4. latency: bar i at step t sees what its sensors measured at step max(t - L, 0), L =
   ``observation_delay``, or with ``observation_delay_random`` L drawn uniformly from
   {0, ..., observation_delay} per bar and per step (a ring buffer of the last L + 1 measurements,
   filled with the reset's measurement).

Every random number comes from the generator passed in (the env's ``np_random``), drawn in the
order above with fixed shapes (one draw per slot, empty or not), and nothing is drawn for a model
that is off: a seed fixes the whole episode, and with every field at its default ``active`` is
False and the env never calls this module. Vectorised over bars and slots (no Python loop).
"""

from __future__ import annotations

import numpy as np

from .geometry import segment_closest
from .observations import NEIGHBOR, ObservationLayout

#: Config fields of the sensing models (each "perfect" at its default).
SENSING_FIELDS = (
    "sensing_position_noise",
    "sensing_orientation_noise",
    "sensing_velocity_noise",
    "sensing_turn_rate_noise",
    "sensing_drop_probability",
    "sensing_range",
    "observation_delay",
    "observation_delay_random",
)

#: Entries of the ``own_velocity`` field: (v_forward, v_side) m/s, then omega rad/s.
OWN_LINEAR, OWN_OMEGA = slice(0, 2), 2


class SensingModel:
    """The config's sensing models for one env; ``begin`` at every reset, ``observe`` at every step."""

    def __init__(self, cfg, layout: ObservationLayout, scenario):
        self.cfg, self.layout, self.scenario = cfg, layout, scenario
        self.pos_sigma = cfg.sensing_position_noise
        self.angle_sigma = cfg.sensing_orientation_noise
        self.vel_sigma = cfg.sensing_velocity_noise
        self.turn_sigma = cfg.sensing_turn_rate_noise
        self.drop = cfg.sensing_drop_probability
        self.range = cfg.sensing_range
        self.delay = cfg.observation_delay
        self.delay_random = cfg.observation_delay_random and self.delay > 0
        self.active = (
            max(self.pos_sigma, self.angle_sigma, self.vel_sigma, self.turn_sigma, self.drop, self.range) > 0
            or self.delay > 0
        )
        self._buffer = None
        self._t = 0

    def begin(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The reset's observation; fills the latency buffer with it."""
        measured = self.measure(obs, rng)
        if self.delay > 0:
            self._buffer = np.repeat(measured[None], self.delay + 1, axis=0)
            self._t = 0
        return self._delayed(rng) if self.delay > 0 else measured

    def observe(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One step's observation (N, size) float32 from the perfect one (left unchanged)."""
        measured = self.measure(obs, rng)
        if self.delay == 0:
            return measured
        self._t += 1
        self._buffer[self._t % (self.delay + 1)] = measured
        return self._delayed(rng)

    # ---------------------------------------------------------------- steps
    def measure(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Steps 1-3 (noise, own velocity noise, drops and range) on a copy of ``obs``."""
        out = np.array(obs, dtype=np.float32, copy=True)
        layout, k = self.layout, self.layout.n_slots
        n = len(out)
        block = layout.neighbor_block(out).astype(float)  # (N, K, NEIGHBOR.size)
        present = block[..., NEIGHBOR.present][..., 0] > 0.5
        h_i = out[:, layout.own_half_length].astype(float)  # (N, 1)
        if self.pos_sigma > 0 or self.angle_sigma > 0:
            rel = block[..., NEIGHBOR.rel_position]
            if self.pos_sigma > 0:
                rel = rel + self.pos_sigma * rng.standard_normal((n, k, 2))
            sin_cos = block[..., NEIGHBOR.rel_orientation]
            dtheta = np.arctan2(sin_cos[..., 0], sin_cos[..., 1])
            if self.angle_sigma > 0:
                dtheta = dtheta + self.angle_sigma * rng.standard_normal((n, k))
            u_j = np.stack((np.cos(dtheta), np.sin(dtheta)), axis=-1)
            own_axis = np.broadcast_to((1.0, 0.0), rel.shape)  # bar i lies along x of its own frame
            h_j = np.where(present, block[..., NEIGHBOR.half_length][..., 0], 1.0)  # empty slots: any length
            d = segment_closest(np.zeros_like(rel), own_axis, h_i, rel, u_j, h_j)[0]
            block[..., NEIGHBOR.rel_position] = rel
            block[..., NEIGHBOR.rel_orientation] = np.stack((np.sin(dtheta), np.cos(dtheta)), axis=-1)
            block[..., NEIGHBOR.distance] = d[..., None]
        if self.pos_sigma > 0:  # the scenario's own block (the orchard's trunks; nothing by default)
            self.scenario.add_position_noise(out, h_i, self.pos_sigma, rng)
        velocity = out[:, layout.own_velocity]  # a view: (v_forward, v_side, omega)
        if self.vel_sigma > 0:
            velocity[:, OWN_LINEAR] += self.vel_sigma * rng.standard_normal((n, 2))
        if self.turn_sigma > 0:
            velocity[:, OWN_OMEGA] += self.turn_sigma * rng.standard_normal(n)
        if self.drop > 0:
            present &= rng.random((n, k)) >= self.drop
        if self.range > 0:
            present &= block[..., NEIGHBOR.distance][..., 0] <= self.range
        block[~present] = 0.0
        out[:, layout.neighbors] = block.reshape(n, -1)
        return out

    def _delayed(self, rng: np.random.Generator) -> np.ndarray:
        """Step 4: every bar's row from the measurement ``L`` steps back (not before the reset's)."""
        lag = rng.integers(0, self.delay + 1, size=self.cfg.n_bars) if self.delay_random else self.delay
        rows = np.maximum(self._t - lag, 0) % (self.delay + 1)
        if self.delay_random:
            return self._buffer[rows, np.arange(self.cfg.n_bars)]
        return self._buffer[rows].copy()
