"""The paper's aggregation law (eq. 13, consensus sign corrected) as the expert policy.

State form, ``swarm_law``: gradient descent on the env's Lyapunov potential J
(``barswarm_env.metrics``; consensus sign corrected, docs/paper-departures.md, point 3),

    p_dot_i     = - sum_j grad_{p_i} d_ij f(d_ij)
    theta_dot_i = - sum_j grad_{theta_i} d_ij f(d_ij) + k_c sum_j sin(theta_j - theta_i)

over the graph neighbours j (nematic: sin(2 (theta_j - theta_i)) / 2; none: 0), with
the pair force f(d) = a d - b / d^2 (``barrier="centreline"``, the paper's) or
f(d) = a d - b / (d - 2 r)^2 (``barrier="clearance"``, r = ``contact_radius``).

Observation form, ``SwarmLawPolicy``: the same law computed by each agent from
its own observation only (decentralised), in its own frame, on the neighbours
its slots carry (it warns once if a bar has more graph neighbours than slots), then

1. saturation: a command above ``max_speed`` or ``max_turn_rate`` is scaled
   down as a whole (a positive multiple of a descent direction keeps J_dot <= 0);
2. step-size control: the largest of ``step_candidates`` whose held step lowers
   the agent's local share of J by a sufficient amount (Armijo);
3. a sampled-data clearance guard (docs/paper-departures.md, point 6): the law is continuous-time but the env holds
   each command for ``dt``; so the command is also scaled so that over the
   guard's horizon (``dt``, plus the robots' tracking lag for unicycles) no
   neighbour's clearance d_ij - 2 r shrinks by more than ``guard_fraction`` of
   half of it. The other half belongs to the neighbour, which runs the same
   guard in the same period, so the pair together closes at most that fraction.
   Scaling again keeps J_dot <= 0.

Beyond the paper, for imperfect sensing: a barrier floor and the robust option (``baselines.robust_sensing``).
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from dataclasses import dataclass

import numpy as np

from barswarm_env.geometry import distance_gradient, segment_closest, unit
from barswarm_env.graph import edges_from_adjacency
from barswarm_env.kernels import CONSENSUS_CODES
from barswarm_env.metrics import consensus_potential, consensus_torque, pair_force, pair_potential
from barswarm_env.observations import NEIGHBOR
from barswarm_env.snapshot import backend_name

from .adapter_registry import expert_adapter
from .expert_kernels import closest_to_slots
from .law_kernel import expert_velocities, law_terms
from .robust_sensing import law_barrier, overlap_normal, robust_guard_lag, sensing_margin


def swarm_law(
    poses, half_length, adjacency, attraction, repulsion, consensus_gain, consensus="paper", offset=0.0, floor=0.0
):
    """Unsaturated law: (N, 3) world-frame (x_dot, y_dot, theta_dot) for poses (N, 3).

    ``offset``, ``floor``: the barrier's (``metrics.barrier_of``); 0, 0 is the paper's b / d.
    """
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    h = np.broadcast_to(np.asarray(half_length, dtype=float), (n,))
    edges = edges_from_adjacency(adjacency)
    i, j = edges.T
    u = unit(poses[:, 2])
    p = poses[:, :2]
    d, t, s, w = segment_closest(p[i], u[i], h[i], p[j], u[j], h[j])
    grad_i, grad_j = distance_gradient(w, d, t, s, u[i], u[j], h[i], h[j])
    force = pair_force(d, attraction, repulsion, offset, floor)[:, None]
    torque = consensus_torque(poses[j, 2] - poses[i, 2], consensus_gain, consensus)
    out = np.zeros((n, 3))
    for k in range(3):
        out[:, k] = -np.bincount(i, force[:, 0] * grad_i[:, k], n) - np.bincount(j, force[:, 0] * grad_j[:, k], n)
    out[:, 2] += np.bincount(i, torque, n) - np.bincount(j, torque, n)
    return out


@dataclass(frozen=True)
class ExpertSettings:
    """Tunables of the expert beyond the env config (the law's gains come from the env)."""

    #: Share of a bar's half of the clearance it may close in one control period.
    guard_fraction: float = 0.5
    #: Turn the clearance guard off to run the bare (saturated) law.
    clearance_guard: bool = True
    #: Flip the consensus sign back to the paper's printed (wrong) eq. 13.
    printed_sign: bool = False
    #: Unicycle embodiment: the bar law is slowed by this factor (any positive gain is still
    #: gradient descent on J). Backlash and tracking lag make a carried bar's pose jitter by
    #: millimetres, and near rest the law's stiffness (2b/d^3, ~80 /s) would turn that jitter
    #: into commands chattering at saturation.
    unicycle_law_gain: float = 0.1
    #: Unicycle embodiment: the carried bar follows a command with a lag (the robots turn, then
    #: drive), so the clearance guard plans over dt plus this many seconds.
    unicycle_guard_lag: float = 0.5
    #: Unicycle embodiment, eq. 29: feed-forward gain k1 and endpoint-error gain k2 (1/s).
    endpoint_feedforward: float = 1.0
    endpoint_gain: float = 2.0
    #: Unicycle embodiment: share of robot_max_speed the feed-forward may use at a bar's faster
    #: end; the rest is kept for the endpoint-error feedback, which holds the robots' spacing.
    endpoint_speed_share: float = 0.7
    #: Step-size control: try these fractions of the command, largest first, and keep
    #: the first whose held step lowers the agent's local potential (empty: off).
    step_candidates: tuple = (1.0, 0.5, 0.25, 0.125, 0.0625)
    #: Barrier floor (m) of the law when the env's has none: below it b / d goes on along its tangent, so an
    #: observed overlap gives a finite push apart (bars not in contact are 2 contact_radius apart, far above).
    distance_floor: float = 1e-3
    #: Robust to imperfect sensing (off: the paper's law): the clearance guard keeps ``sensing_margin``
    #: (``noise_sigmas`` standard deviations of the env's sensing noise) on top of the contact distance,
    #: and plans over the observation and command delays too (``robust_guard_horizon``).
    robust: bool = False
    #: Robust guard: how many standard deviations of the observed distance's noise it keeps clear.
    noise_sigmas: float = 4.0
    #: Robust guard: control periods added to its horizon per step of observation or command delay.
    delay_periods: float = 3.0


def saturation_scale(velocity, max_speed: float, max_turn_rate: float):
    """Factor in (0, 1] per bar that brings (N, 3) velocity within both limits."""
    velocity = np.asarray(velocity, dtype=float)
    excess = np.maximum(
        np.linalg.norm(velocity[..., :2], axis=-1) / max_speed, np.abs(velocity[..., 2]) / max_turn_rate
    )
    return 1.0 / np.maximum(1.0, excess)


@dataclass(frozen=True)
class Neighbourhood:
    """One agent's view of its neighbour slots in its own frame (arrays ``[..., K]``)."""

    rel: np.ndarray  # [..., K, 2] neighbour midpoints
    u_j: np.ndarray  # [..., K, 2] neighbour directions
    h_i: np.ndarray  # [..., 1] own half length
    h_j: np.ndarray  # [..., K]
    dtheta: np.ndarray  # [..., K] theta_j - theta_i (wrapped orientations)
    present: np.ndarray  # [..., K] bool


def neighbourhood(obs, layout) -> Neighbourhood:
    """Decode observations ``[..., layout.size]``; empty slots get a harmless stand-in bar."""
    obs = np.asarray(obs, dtype=float)
    nb = layout.neighbor_block(obs)
    present = nb[..., NEIGHBOR.present][..., 0] > 0.5
    h_i = obs[..., layout.own_half_length]
    sin, cos = nb[..., NEIGHBOR.rel_orientation][..., 0], nb[..., NEIGHBOR.rel_orientation][..., 1]
    far = np.broadcast_to(2.0 * (1.0 + h_i), present.shape)
    rel = np.where(present[..., None], nb[..., NEIGHBOR.rel_position], np.stack((0 * far, far), axis=-1))
    norm = np.where(present, np.hypot(cos, sin), 1.0)
    u_j = np.where(present[..., None], np.stack((cos, sin), axis=-1) / norm[..., None], (1.0, 0.0))
    h_j = np.where(present, nb[..., NEIGHBOR.half_length][..., 0], 1.0)
    return Neighbourhood(rel, u_j, h_i, h_j, np.arctan2(sin, cos), present)


def own_gradient(w, d, t, h_i, rel=None):
    """Gradient of d_ij w.r.t. the agent's own (x, y, theta) in its own frame, ``[..., K, 3]``.

    ``distance_gradient`` for the own bar at the origin along (1, 0): the unit normal
    n = w / d, and d theta: h_i (2 t - 1) n . (0, 1). Where d = 0 (an observed overlap) the
    normal is undefined; with ``rel`` (the neighbour midpoints) it is then ``overlap_normal``.
    """
    n = w / np.where(d > 0, d, 1.0)[..., None]
    if rel is not None:
        n = np.where((d > 0)[..., None], n, overlap_normal(rel))
    grad = np.empty(n.shape[:-1] + (3,))
    grad[..., :2] = n
    grad[..., 2] = h_i * (2.0 * t - 1.0) * n[..., 1]
    return grad


def local_law(nbh: Neighbourhood, config, settings: ExpertSettings = ExpertSettings()):
    """Law in the agent's frame: ``(velocity [..., 3], d [..., K], rate [..., K, 3])``.

    ``rate . velocity`` is d_dot_ij caused by the agent's own motion (the gradient
    of d_ij w.r.t. its own pose); ``d`` is inf in empty slots.
    """
    still = np.zeros(nbh.rel.shape[:-2] + (1, 3))
    d, t, _, w = closest_to_slots(still, nbh.rel, nbh.u_j, nbh.h_i, nbh.h_j)
    d, t, w = d[..., 0, :], t[..., 0, :], w[..., 0, :, :]
    grad_i = own_gradient(w, d, t, nbh.h_i, nbh.rel)
    d_safe = np.where(nbh.present, d, 1.0)
    barrier = law_barrier(config, settings)
    force = np.where(nbh.present, pair_force(d_safe, config.attraction, config.repulsion, *barrier), 0.0)
    velocity = -np.einsum("...k,...kc->...c", force, grad_i)
    sign = -1.0 if settings.printed_sign else 1.0
    torque = np.where(nbh.present, consensus_torque(nbh.dtheta, config.consensus_gain, config.consensus), 0.0)
    velocity[..., 2] += sign * torque.sum(axis=-1)
    return velocity, np.where(nbh.present, d, np.inf), grad_i


def local_potential(nbh: Neighbourhood, config, displacement, settings: ExpertSettings = ExpertSettings()):
    """The agent's view of its part of J after moving by ``displacement`` ``[..., T, 3]`` (neighbours fixed)."""
    d = closest_to_slots(displacement, nbh.rel, nbh.u_j, nbh.h_i, nbh.h_j)[0]
    return _potential_at(nbh, config, d, displacement[..., :, None, 2], settings)


def _potential_at(nbh: Neighbourhood, config, d, rotation, settings: ExpertSettings = ExpertSettings()):
    """Local potential from distances ``d`` ``[..., T, K]`` after the own bar turned by ``rotation``."""
    with np.errstate(divide="ignore"):
        value = pair_potential(d, config.attraction, config.repulsion, *law_barrier(config, settings))
    value = value + consensus_potential(nbh.dtheta[..., None, :] - rotation, config.consensus_gain, config.consensus)
    return np.where(nbh.present[..., None, :], value, 0.0).sum(axis=-1)


def _rows(nbh: Neighbourhood, rows) -> Neighbourhood:
    """The agents ``rows`` of a flattened (M, K) neighbourhood."""
    return Neighbourhood(*(getattr(nbh, f.name)[rows] for f in dataclasses.fields(Neighbourhood)))


def _flat(nbh: Neighbourhood) -> Neighbourhood:
    k = nbh.present.shape[-1]
    return Neighbourhood(
        nbh.rel.reshape(-1, k, 2), nbh.u_j.reshape(-1, k, 2), nbh.h_i.reshape(-1, 1),
        nbh.h_j.reshape(-1, k), nbh.dtheta.reshape(-1, k), nbh.present.reshape(-1, k),
    )  # fmt: skip


def step_scale(
    nbh: Neighbourhood, config, velocity, dt: float, candidates, d_now=None, settings: ExpertSettings = ExpertSettings()
) -> np.ndarray:
    """Largest candidate factor whose held step lowers the agent's local potential (Armijo), else 0.

    The largest candidate is tried for every agent, then all the others at once for the agents it
    did not satisfy (two batches whatever the number of candidates); each agent keeps the first
    that satisfies it. ``d_now`` (``[..., K]``, the law's distances) saves recomputing the present potential.
    """
    lead = np.shape(velocity)[:-1]
    flat, v = _flat(nbh), np.asarray(velocity, dtype=float).reshape(-1, 3)
    if d_now is None:
        now = local_potential(flat, config, np.zeros((len(v), 1, 3)), settings)[:, 0]
    else:
        now = _potential_at(flat, config, np.reshape(d_now, (len(v), 1, -1)), 0.0, settings)[:, 0]
    speed_sq = np.einsum("nc,nc->n", v, v)
    taus = np.asarray(candidates, dtype=float)
    scale, todo = np.zeros(len(v)), np.arange(len(v))
    for group in (taus[:1], taus[1:]):
        if not len(todo) or not len(group):
            break
        value = local_potential(_rows(flat, todo), config, (group * dt)[:, None] * v[todo, None, :], settings)
        ok = value <= now[todo, None] - (ARMIJO * group * dt) * speed_sq[todo, None]
        first, hit = np.argmax(ok, axis=1), ok.any(axis=1)
        scale[todo[hit]] = group[first[hit]]
        todo = todo[~hit]
    return scale.reshape(lead)


def guard_scale(velocity, d, rate, bar_radius: float, dt: float, fraction: float, margin: float = 0.0):
    """Factor in (0, 1] per bar keeping each neighbour's clearance shrink per step within its share.

    ``margin`` (m) is kept clear on top of the contact distance 2 ``bar_radius`` (the robust expert's)."""
    closing = -np.einsum("...kc,...c->...k", rate, velocity)  # -d_dot_ij, > 0 when approaching
    allowed = fraction * 0.5 * np.maximum(d - 2.0 * bar_radius - margin, 0.0) / dt
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(closing > allowed, allowed / closing, 1.0)
    return np.min(ratio, axis=-1, initial=1.0)


ARMIJO = 0.1  # sufficient-decrease constant of the step-size control


class SwarmLawPolicy:
    """Decentralised expert: ``policy(observations) -> actions`` for a barswarm env.

    The bar-level command is carried out by the embodiment's expert adapter
    (``expert_adapter``): directly for bars, by the two robots for unicycles
    (``baselines.unicycle``: eq. 29 and the corrected eqs. 30-31).
    """

    def __init__(self, env, settings: ExpertSettings = ExpertSettings()):
        base = getattr(env, "unwrapped", env)
        self.config = base.config
        self.layout = base.obs_layout
        self.settings = settings
        self._env = base
        self.adapter = expert_adapter(self.config)
        #: Time over which the guard lets a bar close its share of a clearance: the control period,
        #: plus the robots' tracking lag when robots carry the bar.
        self.guard_horizon = self.config.dt + self.adapter.guard_lag(settings) + robust_guard_lag(self.config, settings)
        #: Clearance (m) the guard keeps on top of contact (``sensing_margin``: 0 unless ``settings.robust``).
        self.guard_margin = sensing_margin(self.config, settings)
        # Every possible neighbour has a slot: the law on the graph is always fully observed.
        self._slots_checked = self.config.n_slots >= self.config.n_bars - 1
        #: The law in one compiled loop over bars (``baselines.law_kernel``) when the env's backend is
        #: numba (``snapshot.backend_name``: unless BARSWARM_BACKEND=numpy), else the numpy reference.
        self.compiled = backend_name() == "numba"

    def check_slots(self) -> bool:
        """Warn (once per policy) if a bar has more graph neighbours than observation slots; True if it did."""
        if self._slots_checked or getattr(self._env, "edges", None) is None:
            return False
        cfg = self.config
        degree = int(np.bincount(self._env.edges.ravel(), minlength=cfg.n_bars).max(initial=0))
        if degree <= cfg.n_slots:
            return False
        self._slots_checked = True
        warnings.warn(
            f"SwarmLawPolicy: a bar has {degree} neighbours on the {cfg.topology} graph but its observation "
            f"carries {cfg.n_slots} (observed_neighbors={cfg.observed_neighbors}): the expert runs the law on "
            f"each bar's {cfg.n_slots} nearest only, not on the graph; set observed_neighbors={cfg.n_bars - 1} "
            "(barswarm_env.sizing.sized_kwargs does) to run the whole law",
            UserWarning,
            stacklevel=3,
        )
        return True

    @functools.cached_property
    def _law_kernel_args(self) -> tuple:
        """The arguments of ``law_kernel.law_velocities`` after the observations (see its docstring), built once."""
        cfg, settings = self.config, self.settings
        law = (cfg.attraction, cfg.repulsion, *law_barrier(cfg, settings), cfg.consensus_gain,
               CONSENSUS_CODES[cfg.consensus], -1.0 if settings.printed_sign else 1.0, self.adapter.law_gain(settings))
        limits = (cfg.max_speed, cfg.max_turn_rate, cfg.dt, ARMIJO)
        guard = (float(settings.clearance_guard), cfg.contact_radius, self.guard_horizon, settings.guard_fraction,
                 self.guard_margin)  # fmt: skip
        arrays = (np.array(x, dtype=float) for x in (law, limits, settings.step_candidates, guard))
        return (self.layout.kernel_fields, self.layout.n_slots, *arrays)

    def body_velocity(self, obs: np.ndarray) -> np.ndarray:
        """Saturated, guarded body-frame velocity (N, 3) for stacked observations (N, size)."""
        if self.compiled:
            return expert_velocities(obs, self._law_kernel_args)
        return self.body_velocity_numpy(obs)

    def law_terms(self, obs: np.ndarray):
        """``local_law`` on stacked observations (N, size); compiled: ``law_kernel.law_terms`` (0 empty rates)."""
        if self.compiled:
            return law_terms(obs, self._law_kernel_args)
        return local_law(neighbourhood(obs, self.layout), self.config, self.settings)

    def body_velocity_numpy(self, obs: np.ndarray) -> np.ndarray:
        """``body_velocity`` in vectorised numpy (the reference the compiled law is checked against)."""
        nbh = neighbourhood(obs, self.layout)
        return self.limited(nbh, *local_law(nbh, self.config, self.settings))

    def limited(self, nbh: Neighbourhood, velocity, d, rate) -> np.ndarray:
        """The law's velocity ``[..., 3]`` (``local_law``'s terms on ``nbh``) after the adapter's gain, the
        saturation, the step-size control and the clearance guard: what ``body_velocity_numpy`` returns."""
        cfg = self.config
        velocity = self.adapter.law_gain(self.settings) * velocity
        velocity = velocity * saturation_scale(velocity, cfg.max_speed, cfg.max_turn_rate)[..., None]
        if self.settings.step_candidates:
            d_now = np.where(nbh.present, d, 1.0)
            scale = step_scale(nbh, cfg, velocity, cfg.dt, self.settings.step_candidates, d_now, self.settings)
            velocity = velocity * scale[..., None]
        if self.settings.clearance_guard:
            fraction, margin = self.settings.guard_fraction, self.guard_margin
            factor = guard_scale(velocity, d, rate, cfg.contact_radius, self.guard_horizon, fraction, margin)
            velocity = velocity * factor[..., None]
        return velocity

    def __call__(self, observations: dict) -> dict:
        agents = list(observations)
        if not agents:
            return {}
        self.check_slots()
        obs = np.array([observations[a] for a in agents])  # (np.stack checks more, at twice the cost)
        act = carry_out(self.body_velocity(obs), obs, self.layout, self.config, self.settings)
        return dict(zip(agents, act.astype(np.float32)))


def carry_out(velocity, obs, layout, config, settings: ExpertSettings = ExpertSettings()) -> np.ndarray:
    """Actions that execute body-frame bar velocities (N, 3), by the embodiment's expert adapter:
    (N, 3) bar actions directly, (N, 4) robot actions for unicycles (paper V-A: robots carry the bar's ends)."""
    return expert_adapter(config).actions(velocity, obs, layout, config, settings)
