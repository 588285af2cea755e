"""The formation-aware neighbour guard of the orchard expert in transit (baselines/formation_guard.py).

Oracles: shapely distances under finite translations (a common translation changes no distance,
the credit is the own translation's closing rate), brute force over random guard inputs, and
rollouts of the old guard (``FormationGuard(enabled=False)``) against the new one.
"""

import numpy as np
import pytest
from shapely.geometry import LineString

from barswarm_env import barswarm_v0
from baselines.formation_guard import FormationGuard, formation_credit, formation_guard
from baselines.orchard_expert import OrchardExpertPolicy
from baselines.swarm_law import guard_scale, local_law, neighbourhood

SEED = 9001  # a tuning seed


def transit_obs(embodiment="unicycle", steps=60):
    env = barswarm_v0.parallel_env(scenario="orchard_transit", embodiment=embodiment)
    obs, _ = env.reset(seed=SEED)
    policy = OrchardExpertPolicy(env, formation=FormationGuard(enabled=True))
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
    return env, policy, np.stack([obs[a] for a in env.unwrapped.possible_agents]).astype(float)


def transit_terms():
    """(config, policy, observations, neighbourhood, distances, their gradients, common translation) mid-transit."""
    env, policy, obs = transit_obs()
    cfg = env.unwrapped.config
    nbh = neighbourhood(obs, policy.layout)
    _, d, rate = local_law(nbh, cfg, policy.settings)
    _, common = policy.goal_split(nbh, policy.goal_offset(obs))
    return cfg, policy, obs, nbh, d, rate, common


def segment(centre, direction, h):
    return LineString([centre - h * direction, centre + h * direction])


def test_credit_is_the_common_translations_closing_rate_which_the_neighbour_takes_back():
    cfg, policy, obs, nbh, d, rate, common = transit_terms()
    eps = 1e-6
    checked = 0
    for i in range(len(obs)):
        c = common[i, :2]
        own = segment(np.zeros(2), np.array([1.0, 0.0]), nbh.h_i[i, 0])
        for k in np.flatnonzero(nbh.present[i]):
            other = segment(nbh.rel[i, k], nbh.u_j[i, k], nbh.h_j[i, k])
            d0 = own.distance(other)
            moved = segment(eps * c, np.array([1.0, 0.0]), nbh.h_i[i, 0])
            both = segment(nbh.rel[i, k] + eps * c, nbh.u_j[i, k], nbh.h_j[i, k])
            assert abs(moved.distance(both) - d0) < 1e-9  # a common translation changes no distance
            closing = -(moved.distance(other) - d0) / eps  # the own translation alone
            np.testing.assert_allclose(-rate[i, k, :2] @ c, closing, atol=1e-5)
            checked += 1
    credit = formation_credit(rate, common[:, :2], d - 2 * cfg.contact_radius, 1.0, policy.formation.margin)
    far = d - 2 * cfg.contact_radius >= 2 * policy.formation.margin
    expected = np.maximum(-np.einsum("nkc,nc->nk", rate[..., :2], common[:, :2]), 0.0)
    np.testing.assert_allclose(credit[far], expected[far])
    assert checked > 0 and (credit[far] > 0).any()


def test_a_common_translation_passes_whole_where_the_plain_guard_slows_it():
    cfg, policy, obs, nbh, d, rate, common = transit_terms()
    clearance = d - 2 * cfg.contact_radius
    credit = formation_credit(rate, common[:, :2], clearance, 1.0, policy.formation.margin)
    free = np.all(np.where(nbh.present, clearance, np.inf) >= 2 * policy.formation.margin, axis=1)
    out = formation_guard(common, common, d, rate, cfg.contact_radius, policy.guard_horizon, 0.5, credit)
    np.testing.assert_allclose(out[free], common[free])
    plain = guard_scale(common, d, rate, cfg.contact_radius, policy.guard_horizon, 0.5)
    assert free.any() and (plain[free] < 0.99).any()


def test_guarded_velocity_keeps_every_closing_within_its_allowance_by_brute_force():
    rng = np.random.default_rng(0)
    n, k, r, horizon, fraction = 200, 6, 0.07, 0.55, 0.5
    rate = rng.normal(size=(n, k, 3))
    d = rng.uniform(0.0, 1.0, size=(n, k))
    velocity, common = rng.normal(size=(n, 3)), np.zeros((n, 3))
    common[:, :2] = rng.normal(size=(n, 2))
    credit = rng.uniform(0.0, 0.3, size=(n, k)) * rng.integers(0, 2, size=(n, k))
    out = formation_guard(velocity, common, d, rate, r, horizon, fraction, credit)
    allowed = fraction * 0.5 * np.maximum(d - 2 * r, 0.0) / horizon + credit
    closing = -np.einsum("nkc,nc->nk", rate, out)
    assert np.all(closing <= allowed + 1e-9)
    # out = alpha * common + s * (velocity - common) with alpha, s in [0, 1]
    basis = np.stack((common, velocity - common), axis=-1)
    coef = np.array([np.linalg.lstsq(basis[m], out[m], rcond=None)[0] for m in range(n)])
    np.testing.assert_allclose(np.einsum("ncj,nj->nc", basis, coef), out, atol=1e-9)
    assert np.all(coef > -1e-9) and np.all(coef < 1 + 1e-9)
    # without a common part nor a credit it is the aggregation expert's guard
    plain = formation_guard(velocity, 0 * common, d, rate, r, horizon, fraction, 0 * credit)
    np.testing.assert_allclose(plain, velocity * guard_scale(velocity, d, rate, r, horizon, fraction)[:, None])


def centroid_progress(embodiment, formation, steps):
    env = barswarm_v0.parallel_env(scenario="orchard_transit", embodiment=embodiment)
    obs, _ = env.reset(seed=SEED)
    policy = OrchardExpertPolicy(env, formation=formation)
    x0 = env.unwrapped.poses[:, 0].mean()
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
    m = env.unwrapped.swarm_metrics()
    return env.unwrapped.poses[:, 0].mean() - x0, m


def test_unicycle_swarm_moves_towards_the_goal_with_the_formation_guard_only():
    gained, m = centroid_progress("unicycle", FormationGuard(enabled=True), 300)
    old, _ = centroid_progress("unicycle", FormationGuard(enabled=False), 300)
    assert m["collisions"] == 0 and m["static_collisions"] == 0
    assert gained > 2.5  # m in 15 s, over 0.16 m/s (tuning seed 9001: 4.1 m)
    assert old < 1.5  # the guard that assumes still neighbours: 1.07 m


def test_aggregate_preset_ignores_the_formation_guard():
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", embodiment="unicycle")
    obs, _ = env.reset(seed=SEED)
    on = OrchardExpertPolicy(env, formation=FormationGuard(enabled=True))
    off = OrchardExpertPolicy(env, formation=FormationGuard(enabled=False))
    for _ in range(20):
        a, b = on(obs), off(obs)
        assert all(np.array_equal(a[x], b[x]) for x in a)
        obs, *_ = env.step(a)


@pytest.mark.parametrize("field, value", [("share", 1.5), ("share", -0.1), ("margin", 0.0), ("deviation_gain", -1.0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FormationGuard(**{field: value})
