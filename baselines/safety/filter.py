"""SafetyFilter: each bar's proposed action changed as little as possible to keep its clearances.

Decentralised: bar i's filtered action depends on its own observation row only (its
velocity, half length, observed neighbours, and in the orchard its observed trunks,
read through ``obs_layout``, ``NEIGHBOR`` and ``scenario_slices["trunks"]``). Per bar it
solves the QP

    minimise |a - a_proposed|^2  over a in [-1, 1]^3 (the bar's normalised twist, ``bodies``)
    subject to one barrier condition per observed neighbour and trunk (``barrier``)

with ``qp.min_change`` on the ``ShieldSettings.qp_constraints`` conditions nearest to
binding, all bars at once; every condition is then checked at the solution. The
actuator's lag is predicted from the observed velocity and re-evaluated at the first
solution (two solves). A bar whose QP has no feasible point, or whose solution breaks a
condition left out of the QP, is stopped (action 0: the safe stop) and counted as a
fallback.

When the env's backend is numba the whole twist step runs in one compiled loop over bars
(``kernel.filter_twists``, the same formulas); ``filter_twist_numpy`` is the numpy reference.

The bar's action is its twist; the unicycles' robot commands are turned into the carried
bar's twist and a changed twist back into robot commands (``bodies``). See
docs/safety-filter.md for what the filter guarantees and what it does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from barswarm_env.observations import NEIGHBOR, ObservationLayout
from barswarm_env.snapshot import backend_name

from . import kernel
from .barrier import Barriers, linear_constraints, neighbour_barriers, trunk_barriers
from .bodies import body_for
from .qp import min_change
from .settings import ShieldSettings

#: Box constraints of the normalised action, as rows of G a >= b: a_c >= -1 and -a_c >= -1.
_BOX_G = np.concatenate((np.eye(3), -np.eye(3)))
_BOX_B = -np.ones(6)


@dataclass
class FilterStep:
    """What the filter did to one step's actions: per bar, whether it changed it, by how much, fallback."""

    intervened: np.ndarray  # [N] bool
    change: np.ndarray  # [N] |a_filtered - a_proposed| (normalised twist units; the bar's action units)
    fallback: np.ndarray  # [N] bool: no feasible action, stopped


class SafetyFilter:
    """``filter(obs [N, size], actions [N, action size]) -> (actions, FilterStep)`` for one barswarm env."""

    def __init__(self, env, settings: ShieldSettings | None = None):
        base = getattr(env, "unwrapped", env)
        self.config = cfg = base.config
        self.settings = settings if settings is not None else ShieldSettings()
        if not isinstance(self.settings, ShieldSettings):
            raise TypeError(f"settings={self.settings!r} is invalid: must be a ShieldSettings")
        self.layout = base.obs_layout
        agent = base.possible_agents[0]
        #: Widths of one bar's observation (the scenario's blocks included) and action.
        self.obs_size = int(base.observation_space(agent).shape[0])
        self.action_size = int(base.action_space(agent).shape[0])
        #: Row of each agent in the per-bar arrays (failed agents leave the step's dicts, not the rows).
        self.rows = {name: k for k, name in enumerate(base.possible_agents)}
        self.body = body_for(cfg, self.layout)
        self.trunk_slice = getattr(base, "scenario_slices", {}).get("trunks")
        self.scale = self.body.scale  # (N, 3): normalised twist -> (v_forward, v_side, omega)
        self.actuator = self.body.actuator
        #: e_i: largest distance a point of bar i leaves its linearised path when it turns at its top rate for dt.
        self.curvature = cfg.half_lengths * (self.scale[:, 2] * cfg.dt) ** 2 / 2.0
        #: The twist step in one compiled loop over bars (``kernel.filter_twists``) when the env's backend
        #: is numba (``snapshot.backend_name``: unless BARSWARM_BACKEND=numpy), else the numpy reference.
        self.compiled = backend_name() == "numba"
        self._kernel_args = self._make_kernel_args()

    def _make_kernel_args(self) -> tuple:
        """The arguments of ``kernel.filter_twists`` other than the observations, proposals and output."""
        cfg, s = self.config, self.settings
        trunks = np.zeros(6, dtype=np.int64)
        if self.trunk_slice is not None:
            from barswarm_env.scenarios.orchard.scenario import TRUNK

            start, count = self.trunk_slice.start, cfg.observed_trunks
            trunks[:] = (start, count, TRUNK.size, TRUNK.rel_position.start, TRUNK.radius.start, TRUNK.present.start)
        params = np.array((cfg.dt, cfg.contact_radius, s.margin, s.rate, s.qp_constraints, s.tolerance), dtype=float)
        return (
            self.layout.kernel_fields, self.layout.n_slots, trunks,
            np.ascontiguousarray(self.scale, dtype=float), np.ascontiguousarray(self.actuator.linear, dtype=float),
            np.ascontiguousarray(self.actuator.angular, dtype=float), np.ascontiguousarray(self.curvature, dtype=float),
            params,
        )  # fmt: skip

    def relevant_slots(self, obs) -> int:
        """How many of the (nearest-first) neighbour slots can bind any bar this step (at least 1).

        A bar's points move by at most ``reach`` in one period (its speed bound, or its observed
        speed if higher, at its ends); a neighbour whose every condition allows more than that
        (rate / 2 * h - e_i > reach) can never bind, nor can any farther slot.
        """
        cfg, s, lay = self.config, self.settings, self.layout
        v_prev = obs[:, lay.own_velocity]
        h_i = obs[:, lay.own_half_length][:, 0]
        speed = np.maximum(np.hypot(self.scale[:, 0], self.scale[:, 1]), np.hypot(v_prev[:, 0], v_prev[:, 1]))
        turn = np.maximum(self.scale[:, 2], np.abs(v_prev[:, 2]))
        reach = cfg.dt * (speed + h_i * turn)
        nb = lay.neighbor_block(obs)
        present = nb[..., NEIGHBOR.present][..., 0] > 0.5
        h = nb[..., NEIGHBOR.distance][..., 0] - 2.0 * cfg.contact_radius - s.margin
        binds = present & (0.5 * s.rate * h - self.curvature[:, None] <= reach[:, None])
        far = ~binds[:, ::-1]  # slots are nearest first: count back from the last slot that can bind
        last = np.where(binds.any(axis=1), binds.shape[1] - np.argmin(far, axis=1), 0)
        return max(int(last.max(initial=0)), 1)

    def barriers(self, obs) -> Barriers:
        s, cfg, lay = self.settings, self.config, self.layout
        k = self.relevant_slots(obs)
        near = np.concatenate((obs[:, : lay.own_size], obs[:, lay.neighbors][:, : k * NEIGHBOR.size]), axis=1)
        out = neighbour_barriers(near, ObservationLayout(k, lay.body_fields), cfg.contact_radius, s.margin, s.rate)
        if self.trunk_slice is not None:
            from barswarm_env.scenarios.orchard.scenario import TRUNK

            block = obs[:, self.trunk_slice].reshape(len(obs), cfg.observed_trunks, TRUNK.size).astype(float)
            present = block[..., TRUNK.present][..., 0] > 0.5
            radius = np.where(present, block[..., TRUNK.radius][..., 0], 1.0)
            h = obs[:, self.layout.own_half_length][:, 0].astype(float)
            trunks = trunk_barriers(
                block[..., TRUNK.rel_position], radius, present, h, cfg.contact_radius, s.margin, s.rate
            )
            out = out.concat(trunks)
        return out

    def __call__(self, obs, actions):
        """Filtered actions (the embodiment's form) and the ``FilterStep`` (changes in normalised twist units)."""
        obs = np.asarray(obs, dtype=float)
        actions = np.asarray(actions, dtype=float)
        if len(actions) == 0 and len(obs) == 0:
            return actions, FilterStep(np.zeros(0, bool), np.zeros(0), np.zeros(0, bool))
        self._check_shapes(obs, actions, self.action_size)
        x, step = self.filter_twist(obs, self.body.to_twist(actions, obs))
        return self.body.from_twist(x, obs, actions, step.intervened), step

    def filter_agents(self, observations: dict, actions: dict) -> tuple[dict, FilterStep]:
        """The filter on the PettingZoo dicts: ``(actions of the agents in observations, FilterStep)``.

        The step's rows are in the order of ``observations``. Agents absent from it (failed bars,
        which have left the episode) get a zero observation and a zero action in their row, so each
        live bar is filtered with its own per-bar constants; a zero observation has no neighbour
        present, so the padded rows constrain nobody and are dropped from the result. A live bar
        still observes a failed one as a neighbour and takes its half of the pair's margin; the
        failed bar stands still, so the pair closes at most at half the allowed rate.
        """
        agents = list(observations)
        unknown = [a for a in agents if a not in self.rows]
        if unknown:
            raise ValueError(f"observations name agent {unknown[0]!r}, which is not an agent of this env")
        rows = np.array([self.rows[a] for a in agents], dtype=int)
        obs = np.zeros((self.config.n_bars, self.obs_size))
        proposed = np.zeros((self.config.n_bars, self.action_size))
        if agents:
            obs[rows] = np.stack([observations[a] for a in agents])
            proposed[rows] = np.stack([np.asarray(actions[a], dtype=float) for a in agents])
        filtered, step = self(obs, proposed)
        live = FilterStep(step.intervened[rows], step.change[rows], step.fallback[rows])
        out = {a: (filtered[r] if live.intervened[k] else actions[a]) for k, (a, r) in enumerate(zip(agents, rows))}
        return out, live

    def _check_shapes(self, obs, actions, width: int) -> None:
        """ValueError unless obs is (n_bars, obs size) and actions (n_bars, ``width``): every bar, in order.

        The per-bar constants (speed box, actuator, e_i) are indexed by row, so a swarm that lost
        agents (``failures``) or a wrong width would be filtered with another bar's numbers.
        """
        want_obs = (self.config.n_bars, self.obs_size)
        want_act = (self.config.n_bars, width)
        if obs.shape != want_obs or actions.shape != want_act:
            raise ValueError(
                f"SafetyFilter got observations of shape {obs.shape} and actions of shape {actions.shape}: it "
                f"needs {want_obs} and {want_act}, one row per bar of the env in order (a swarm whose agents "
                "left the episode, e.g. with failures, is not supported)"
            )

    def filter_twist(self, obs, proposed):
        """Filtered normalised twists (N, 3) of proposed ones, and the ``FilterStep``."""
        if not self.compiled:
            return self.filter_twist_numpy(obs, proposed)
        fields, n_slots, trunks, scale, linear, angular, curvature, params = self._kernel_args
        obs = np.ascontiguousarray(obs, dtype=float)
        proposed = np.ascontiguousarray(proposed, dtype=float)
        self._check_shapes(obs, proposed, 3)  # the kernel reads both by row and column, unchecked
        out = np.empty((len(obs), kernel.OUT_SIZE))
        kernel.filter_twists(obs, fields, n_slots, trunks, proposed, scale, linear, angular, curvature, params, out)
        k = kernel
        step = FilterStep(out[:, k.OUT_INTERVENED] > 0.5, out[:, k.OUT_CHANGE], out[:, k.OUT_FALLBACK] > 0.5)
        return out[:, k.OUT_TWIST], step

    def filter_twist_numpy(self, obs, proposed):
        """``filter_twist`` in vectorised numpy (the reference the compiled filter is checked against)."""
        barriers = self.barriers(obs)
        v_prev = obs[:, self.layout.own_velocity].astype(float)
        # the actuator's lag at the proposal; then, for the bars the filter changed, at the first solution
        proposed = np.minimum(np.maximum(proposed, -1.0), 1.0)  # np.clip, without its overhead
        lag = self.actuator.lag(v_prev, proposed * self.scale)
        g, b = linear_constraints(barriers, self.scale, v_prev, lag, self.config.dt, self.curvature)
        x, ok = self._solve(proposed, g, b)
        again = np.flatnonzero(np.any(x != proposed, axis=1))
        if len(again):
            lag = self.actuator.lag(v_prev[again], x[again] * self.scale[again], again)
            sub = barriers.rows(again)
            dt, scale = self.config.dt, self.scale[again]
            g, b = linear_constraints(sub, scale, v_prev[again], lag, dt, self.curvature[again])
            x[again], ok[again] = self._solve(proposed[again], g, b)
        x = np.where(ok[:, None], np.minimum(np.maximum(x, -1.0), 1.0), 0.0)  # the safe stop; clip: QP tolerance
        change = np.linalg.norm(x - proposed, axis=1)
        return x, FilterStep(np.any(x != proposed, axis=1), change, ~ok)

    def _solve(self, proposed, g, b):
        """QP on the constraints nearest to binding at the proposal, then every constraint checked.

        Bars whose proposal already satisfies every constraint keep it (the QP's optimum) unsolved.
        """
        tol = self.settings.tolerance
        norm = np.linalg.norm(g, axis=-1)
        slack = np.einsum("nkc,nc->nk", g, proposed) - b
        todo = np.flatnonzero(~np.all(slack >= -tol * np.maximum(1.0, norm), axis=1))
        x, ok = proposed.copy(), np.ones(len(proposed), dtype=bool)
        if len(todo):
            x[todo], ok[todo] = self._solve_rows(proposed[todo], g[todo], b[todo], norm[todo], slack[todo])
        return x, ok

    def _solve_rows(self, proposed, g, b, norm, slack):
        tol = self.settings.tolerance
        m = min(self.settings.qp_constraints, g.shape[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = np.where(norm > 0, slack / norm, np.where(slack >= 0, np.inf, -np.inf))
        pick = np.argpartition(distance, m - 1, axis=1)[:, :m] if m < g.shape[1] else np.arange(m)[None]
        pick = np.broadcast_to(pick, (len(g), m))
        g_qp = np.concatenate((np.take_along_axis(g, pick[..., None], 1), np.broadcast_to(_BOX_G, (len(g), 6, 3))), 1)
        b_qp = np.concatenate((np.take_along_axis(b, pick, 1), np.broadcast_to(_BOX_B, (len(g), 6))), 1)
        x, feasible = min_change(proposed, g_qp, b_qp, tol)
        all_slack = np.einsum("nkc,nc->nk", g, x) - b
        holds = np.all(all_slack >= -tol * np.maximum(1.0, norm), axis=1)
        return x, feasible & holds
