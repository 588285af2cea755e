"""The orchard expert: the aggregation law extended with trunk barriers and a goal attraction.

This goes beyond the paper, which has no obstacles and no goal. Each agent descends, from
its own observation only (decentralised), its local share of

    J_orchard = J  +  sum over its observed trunks phi(g_it)  +  psi(p_i - goal)   (transit),

where J is the env's aggregation potential (the swarm law's part, ``baselines.swarm_law``),
g_it = D_it - contact_radius the clearance from its body to trunk t, D_it the exact
segment-to-disc distance (``barswarm_env.scenarios.orchard.disc_distance``, whose gradient in the own pose is
exact), phi the trunk barrier and psi the goal attraction of ``barswarm_env.scenarios.orchard.potential``
(the same terms the orchard reward pays). The trunks and the goal are read through the
scenario's named observation slices (``scenario_slices["trunks"]``, ``["goal"]``).

The command then gets the aggregation expert's treatment: saturation, Armijo step-size
control on the extended local potential, and the clearance guard, extended to trunks: over
the guard's horizon no trunk clearance may shrink by more than ``guard_fraction`` of itself
(all of it belongs to the bar: a trunk does not move).

In transit the neighbour guard is formation-aware (``baselines.formation_guard``, default on,
``FormationGuard``): the goal pull's common part over the agent's neighbourhood, a rigid motion
of the swarm, passes the Armijo control and the neighbour guard whole; only the motion relative
to it is controlled and guarded, and the own pull's deviation from it is slowed with the law.
``FormationGuard(enabled=False)`` gives the expert as it was before (the aggregate preset, which
has no goal, always runs that).
"""

from __future__ import annotations

import numpy as np

from barswarm_env.scenarios.orchard.disc_distance import segment_disc_distance, segment_disc_distance_grad
from barswarm_env.scenarios.orchard.potential import goal_potential, trunk_barrier
from barswarm_env.scenarios.orchard.scenario import TRUNK

from .formation_guard import FormationGuard, common_drift, formation_credit, formation_guard, saturate_drift
from .guard_kernel import formation_guarded, trunk_guard_scale
from .orchard_kernel import orchard_step_scale
from .orchard_kernel import trunk_terms as kernel_trunk_terms
from .swarm_law import (
    ARMIJO,
    ExpertSettings,
    SwarmLawPolicy,
    guard_scale,
    local_potential,
    neighbourhood,
    saturation_scale,
)

#: Bar embodiment (any body whose expert adapter adds no guard lag of its own): the actuators take
#: up to about a control period to bring a bar from one command to the next, so the guards plan
#: over dt plus this lag (s). Without it, a swarm
#: moving in formation at full speed towards the goal overshot a neighbour's clearance.
BAR_GUARD_LAG = 0.05


class OrchardExpertPolicy(SwarmLawPolicy):
    """``policy(observations) -> actions`` for the orchard scenarios (see the module docstring)."""

    def __init__(
        self,
        env,
        settings: ExpertSettings = ExpertSettings(),
        bar_guard_lag: float = BAR_GUARD_LAG,
        formation: FormationGuard = FormationGuard(),
    ):
        super().__init__(env, settings)
        self.formation = formation
        if self.adapter.guard_lag(settings) == 0.0:  # a body driven by its own actuators (the bar)
            self.guard_horizon += bar_guard_lag
        base = self._env
        if "trunks" not in base.scenario_slices:
            raise ValueError(
                f"OrchardExpertPolicy needs an orchard scenario (a 'trunks' observation block); "
                f"scenario={self.config.scenario!r} has {sorted(base.scenario_slices)}"
            )
        self.trunk_slice = base.scenario_slices["trunks"]
        self.goal_slice = base.scenario_slices.get("goal")
        self.row_slice = base.scenario_slices.get("row_direction")
        self.reach = base.scenario.reach

    # ------------------------------------------------------------ decoding
    def trunk_view(self, obs):
        """(centres [N, M, 2], radii [N, M], present [N, M]) of the observed trunks, own frame."""
        block = obs[..., self.trunk_slice].reshape(*obs.shape[:-1], self.config.observed_trunks, TRUNK.size)
        present = block[..., TRUNK.present][..., 0] > 0.5
        radius = np.where(present, block[..., TRUNK.radius][..., 0], 1.0)
        return block[..., TRUNK.rel_position].astype(float), radius, present

    def goal_offset(self, obs):
        """(goal centre minus own midpoint [N, 2], rows' direction [N, 2]), own frame, or None without a goal."""
        if self.goal_slice is None:
            return None
        return obs[..., self.goal_slice].astype(float), obs[..., self.row_slice].astype(float)

    def goal_terms(self, rel, goal):
        """(psi [N, T], gradient [N, T, 2] in the own frame) for midpoints at ``rel`` [N, T, 2] from the own one."""
        cfg = self.config
        offset, along = goal
        across = np.stack((-along[:, 1], along[:, 0]), axis=-1)
        r = rel - offset[:, None]  # midpoint - goal, own frame
        world = np.stack((np.sum(r * along[:, None], -1), np.sum(r * across[:, None], -1)), axis=-1)
        psi, grad = goal_potential(world, cfg.goal_attraction, cfg.goal_smoothing, cfg.goal_lateral_weight)
        return psi, grad[..., :1] * along[:, None] + grad[..., 1:] * across[:, None]

    # ------------------------------------------------------------ terms
    def trunk_terms(self, h, centres, radius, present):
        """(velocity [N, 3], clearance [N, M] (inf in empty slots), rate [N, M, 3]) of the trunk barrier: in one
        compiled call (``orchard_kernel.trunk_terms``) when ``compiled``."""
        cfg = self.config
        if self.compiled:
            n, m = present.shape
            velocity, g, rate = np.empty((n, 3)), np.empty((n, m)), np.empty((n, m, 3))
            kernel_trunk_terms(
                np.ascontiguousarray(h[:, 0], dtype=float), np.ascontiguousarray(centres, dtype=float),
                np.ascontiguousarray(radius, dtype=float), np.ascontiguousarray(present), self._orchard_args(None),
                velocity, g, rate,
            )  # fmt: skip
            return velocity, g, rate
        pose = np.zeros(centres.shape[:-1] + (3,))
        d, grad = segment_disc_distance_grad(pose, h, centres, radius)
        g = np.where(present, d - cfg.contact_radius, np.inf)
        _, slope = trunk_barrier(g, cfg.trunk_repulsion, self.reach, cfg.clearance_floor)
        velocity = -np.einsum("nm,nmc->nc", np.where(present, slope, 0.0), grad)
        return velocity, g, grad

    def extra_potential(self, displacement, h, centres, radius, present, goal):
        """Trunk barrier plus goal attraction [N, T] after the own bar moved by ``displacement`` [N, T, 3]."""
        cfg = self.config
        d = segment_disc_distance(displacement[:, :, None, :], h[:, None, None], centres[:, None], radius[:, None])
        g = d - cfg.contact_radius
        phi = trunk_barrier(
            np.where(present[:, None], g, np.inf), cfg.trunk_repulsion, self.reach, cfg.clearance_floor
        )[0]
        value = phi.sum(axis=-1)
        if goal is not None:
            value = value + self.goal_terms(displacement[..., :2], goal)[0]
        return value

    def body_velocity(self, obs: np.ndarray) -> np.ndarray:
        cfg, settings = self.config, self.settings
        obs = np.asarray(obs, dtype=float)
        nbh = neighbourhood(obs, self.layout)
        h = nbh.h_i[..., 0]
        centres, radius, present = self.trunk_view(obs)
        goal = self.goal_offset(obs)
        v_law, d, rate = self.law_terms(obs)
        v_trunk, g, trunk_rate = self.trunk_terms(h[:, None], centres, radius, present)
        gain = self.adapter.law_gain(settings)
        velocity = gain * (v_law + v_trunk)  # the unicycle's slower law, as the expert's
        common = None  # the swarm's common translation (transit, formation-aware guard only)
        if goal is not None and not self.formation.enabled:
            velocity[:, :2] -= self.goal_terms(np.zeros((len(obs), 1, 2)), goal)[1][:, 0]  # not slowed
        elif goal is not None:
            own, common = self.goal_split(nbh, goal)
            velocity = velocity + common + self.formation.deviation_gain * gain * (own - common)
        scale = saturation_scale(velocity, cfg.max_speed, cfg.max_turn_rate)
        velocity = velocity * scale[:, None]
        if settings.step_candidates and common is None:
            velocity = velocity * self.step_scale(nbh, velocity, h, centres, radius, present, goal)[:, None]
        elif settings.step_candidates:  # on the motion relative to the common translation (which changes no distance)
            rest = velocity - common
            velocity = common + rest * self.step_scale(nbh, rest, h, centres, radius, present, goal)[:, None]
        if settings.clearance_guard:
            velocity = self.neighbour_guard(velocity, common, d, rate)
            velocity = velocity * self.trunk_guard(velocity, g, trunk_rate)[:, None]
        return velocity

    def neighbour_guard(self, velocity, common, d, rate):
        """Guarded velocity [N, 3]: the formation-aware guard (``baselines.formation_guard``) that keeps the
        ``common`` translation [N, 3] whole where it can, the aggregation expert's if ``common`` is None."""
        cfg, settings = self.config, self.settings
        if common is None:
            horizon, margin = self.guard_horizon, self.guard_margin
            factor = guard_scale(velocity, d, rate, cfg.contact_radius, horizon, settings.guard_fraction, margin)
            return velocity * factor[:, None]
        if self.compiled:  # one call for all bars (``guard_kernel``)
            guarded = np.empty(velocity.shape)
            params = np.array((cfg.contact_radius, self.guard_horizon, settings.guard_fraction, self.formation.share,
                               self.formation.margin))  # fmt: skip
            formation_guarded(velocity, common, d, np.ascontiguousarray(rate), params, guarded)
        else:
            credit = formation_credit(rate, common[:, :2], d - 2.0 * cfg.contact_radius, self.formation.share,
                                      self.formation.margin)  # fmt: skip
            guarded = formation_guard(
                velocity, common, d, rate, cfg.contact_radius, self.guard_horizon, settings.guard_fraction, credit
            )
        # keeping the common part whole can exceed the limits: scale down again (closes nothing faster)
        return guarded * saturation_scale(guarded, cfg.max_speed, cfg.max_turn_rate)[:, None]

    def goal_split(self, nbh, goal):
        """(own saturated goal pull, mean saturated pull of the own bar and its present neighbours), [N, 3] each."""
        n = len(nbh.rel)
        at = np.concatenate((np.zeros((n, 1, 2)), nbh.rel), axis=1)
        pull = saturate_drift(-self.goal_terms(at, goal)[1], self.config.max_speed)
        own, common = np.zeros((n, 3)), np.zeros((n, 3))
        own[:, :2], common[:, :2] = pull[:, 0], common_drift(pull[:, 0], pull[:, 1:], nbh.present)
        return own, common

    def trunk_guard(self, velocity, g, rate):
        """Factor in (0, 1] per bar: no trunk clearance shrinks by more than guard_fraction of it over the horizon."""
        if self.compiled:
            out = np.empty(len(velocity))
            trunk_guard_scale(velocity, g, rate, self.settings.guard_fraction, self.guard_horizon, out)
            return out
        closing = -np.einsum("nmc,nc->nm", rate, velocity)
        allowed = self.settings.guard_fraction * np.maximum(g, 0.0) / self.guard_horizon
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(closing > allowed, allowed / closing, 1.0)
        return np.min(ratio, axis=-1, initial=1.0)

    def step_scale(self, nbh, velocity, h, centres, radius, present, goal):
        """Largest step candidate whose held step lowers the extended local potential (Armijo), else 0.

        As ``swarm_law.step_scale``: the largest candidate for every bar, then all the others at once
        for the bars it did not satisfy; each bar keeps the first that satisfies it.
        """
        dt = self.config.dt
        n = len(velocity)
        if self.compiled:
            return self._compiled_step_scale(nbh, velocity, centres, radius, present, goal)

        def potential(rows, disp):
            sub = type(nbh)(*(getattr(nbh, f)[rows] for f in nbh.__dataclass_fields__))
            g_rows = None if goal is None else (goal[0][rows], goal[1][rows])
            extra = self.extra_potential(disp, h[rows], centres[rows], radius[rows], present[rows], g_rows)
            return local_potential(sub, self.config, disp) + extra

        everyone = np.arange(n)
        now = potential(everyone, np.zeros((n, 1, 3)))[:, 0]
        speed_sq = np.einsum("nc,nc->n", velocity, velocity)
        taus = np.asarray(self.settings.step_candidates, dtype=float)
        scale, todo = np.zeros(n), everyone
        for group in (taus[:1], taus[1:]):
            if not len(todo) or not len(group):
                break
            value = potential(todo, (group * dt)[:, None] * velocity[todo, None, :])
            ok = value <= now[todo, None] - (ARMIJO * group * dt) * speed_sq[todo, None]
            first, hit = np.argmax(ok, axis=1), ok.any(axis=1)
            scale[todo[hit]] = group[first[hit]]
            todo = todo[~hit]
        return scale

    def _orchard_args(self, goal) -> np.ndarray:
        """``orchard`` of ``orchard_kernel.orchard_step_scale`` (and ``trunk_terms``); ``goal`` None: no goal."""
        cfg = self.config
        return np.array(
            (
                cfg.contact_radius, cfg.trunk_repulsion, self.reach, self.reach**2, cfg.clearance_floor,
                float(goal is not None), cfg.goal_attraction, cfg.goal_smoothing, cfg.goal_smoothing**2,
                cfg.goal_lateral_weight,
            ),
            dtype=float,
        )  # fmt: skip

    def _compiled_step_scale(self, nbh, velocity, centres, radius, present, goal):
        """``step_scale`` through ``orchard_kernel.orchard_step_scale`` (the same factors)."""
        cfg = self.config
        n = len(velocity)
        law = self._law_kernel_args[2]
        has_goal = goal is not None
        offset, along = goal if has_goal else (np.zeros((n, 2)), np.zeros((n, 2)))
        orchard = self._orchard_args(goal)
        fields = (nbh.rel, nbh.u_j, nbh.h_i, nbh.h_j, nbh.dtheta, nbh.present)
        out = np.empty(n)
        orchard_step_scale(
            np.ascontiguousarray(velocity, dtype=float), fields, (centres, radius, present), (offset, along), law,
            orchard, np.asarray(self.settings.step_candidates, dtype=float), cfg.dt, ARMIJO, out,
        )  # fmt: skip
        return out
