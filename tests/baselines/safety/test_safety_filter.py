"""The safety filter (baselines.safety) against outside oracles.

* the per-bar QP against scipy's SLSQP on random problems, and infeasible problems reported;
* the endpoint candidates: their minimum against shapely's segment distance, their gradients
  against finite differences;
* rollouts with the filter (random, idle, the adversarial ``charge``, the expert; N = 10 and 30):
  after every step the bars' shapely distances keep a clearance >= 0 and the env counts no contact;
* minimal change (a safe action is returned unchanged, bit for bit), decentralisation (a bar's
  filtered action depends on its own observation row only), on both paths (numpy and compiled),
  and one-line errors.
"""

import numpy as np
import pytest

from barswarm_env import barswarm_v0, kernels
from barswarm_env.sizing import sized_kwargs
from baselines.policies import make_policy
from baselines.safety import SafetyFilter, ShieldSettings, shielded
from baselines.safety.barrier import endpoint_candidates, segment_distance
from baselines.safety.qp import min_change
from tests.support.shapely_oracle import bar_segment

#: The filter's two paths (``BARSWARM_BACKEND``): the numpy reference and the compiled kernel.
BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="no numba"))]


# ---------------------------------------------------------------------------- the QP
def test_min_change_matches_slsqp_on_random_problems():
    optimize = pytest.importorskip("scipy.optimize")
    rng = np.random.default_rng(3)
    rows, n_c = 40, 7
    x0 = rng.uniform(-1, 1, (rows, 3))
    g = rng.normal(size=(rows, n_c, 3))
    feasible_point = rng.uniform(-0.5, 0.5, (rows, 3))  # every problem has this feasible point
    b = np.einsum("rcj,rj->rc", g, feasible_point) - rng.uniform(0, 0.5, (rows, n_c))
    x, ok = min_change(x0, g, b)
    assert ok.all()
    for r in range(rows):
        ref = optimize.minimize(
            lambda y, r=r: np.sum((y - x0[r]) ** 2),
            feasible_point[r],
            jac=lambda y, r=r: 2 * (y - x0[r]),
            constraints=[{"type": "ineq", "fun": lambda y, r=r: g[r] @ y - b[r], "jac": lambda y, r=r: g[r]}],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 500},
        )
        assert ref.success
        assert np.all(g[r] @ x[r] - b[r] >= -1e-9)
        np.testing.assert_allclose(x[r], ref.x, atol=1e-6)


def test_min_change_keeps_a_feasible_point_and_reports_an_infeasible_problem():
    g = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]] * 2)
    b = np.array([[0.5, -1.0], [0.5, 0.0]])  # row 0: 0.5 <= x <= 1; row 1: x >= 0.5 and x <= 0
    x0 = np.array([[0.7, 0.2, -0.3], [0.0, 0.0, 0.0]])
    x, ok = min_change(x0, g, b)
    assert ok.tolist() == [True, False]
    assert np.array_equal(x[0], x0[0])  # already feasible: returned unchanged, bit for bit
    x0[0, 0] = 0.1
    x, ok = min_change(x0, g, b)
    np.testing.assert_allclose(x[0], [0.5, 0.2, -0.3])  # the projection onto the one violated plane


# ------------------------------------------------------------------ the barriers
def _own_frame(rng, n):
    """Random neighbours of an own bar at the origin along x: rel, u_j, h_i, h_j."""
    rel = rng.uniform(-1.0, 1.0, (n, 1, 2))
    phi = rng.uniform(-np.pi, np.pi, (n, 1))
    u_j = np.stack((np.cos(phi), np.sin(phi)), axis=-1)
    return rel, u_j, rng.uniform(0.1, 0.5, (n, 1)), rng.uniform(0.1, 0.5, (n, 1)), phi


def test_least_endpoint_candidate_is_the_shapely_segment_distance():
    rel, u_j, h_i, h_j, phi = _own_frame(np.random.default_rng(5), 300)
    d, _ = endpoint_candidates(rel, u_j, h_i, h_j)
    for k in range(len(rel)):
        own = bar_segment(np.zeros(3), h_i[k, 0])
        other = bar_segment(np.array([*rel[k, 0], phi[k, 0]]), h_j[k, 0])
        if own.intersects(other):
            continue  # crossing bars: distance 0, the candidates are not (that is contact already)
        assert d[k, 0].min() == pytest.approx(own.distance(other), abs=1e-12)


def test_segment_distance_is_the_shapely_distance_crossing_or_not():
    rel, u_j, h_i, h_j, phi = _own_frame(np.random.default_rng(9), 300)
    d = segment_distance(endpoint_candidates(rel, u_j, h_i, h_j)[0], rel, u_j, h_i, h_j)
    crossing = 0
    for k in range(len(rel)):
        own = bar_segment(np.zeros(3), h_i[k, 0])
        other = bar_segment(np.array([*rel[k, 0], phi[k, 0]]), h_j[k, 0])
        crossing += own.intersects(other)
        assert d[k, 0] == pytest.approx(own.distance(other), abs=1e-12)
    assert 10 < crossing < 290  # both kinds drawn


def test_endpoint_candidate_gradients_match_finite_differences():
    rel, u_j, h_i, h_j, phi = _own_frame(np.random.default_rng(6), 50)
    d, grad = endpoint_candidates(rel, u_j, h_i, h_j)
    eps = 1e-7
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = eps
        # move the own bar by ``step``: the neighbour seen from the moved frame
        c, s = np.cos(step[2]), np.sin(step[2])
        shifted = rel - step[:2]
        rel2 = np.stack((c * shifted[..., 0] + s * shifted[..., 1], c * shifted[..., 1] - s * shifted[..., 0]), -1)
        u2 = np.stack((c * u_j[..., 0] + s * u_j[..., 1], c * u_j[..., 1] - s * u_j[..., 0]), -1)
        d2, _ = endpoint_candidates(rel2, u2, h_i, h_j)
        np.testing.assert_allclose((d2 - d) / eps, grad[..., axis], atol=2e-5)


# ----------------------------------------------------------------- rollouts
def _env(n, cycles, **extra):
    kwargs = {"scenario": "paper_simulation"} if n == 10 else sized_kwargs(n)
    return barswarm_v0.parallel_env(**{**kwargs, "max_cycles": cycles, **extra})


def _clearances(env):
    """Every pair's clearance (shapely segment distance - 2 contact_radius) at the env's current poses."""
    base = env.unwrapped
    poses, h = base.poses, base.config.half_lengths
    segments = [bar_segment(p, x) for p, x in zip(poses, h)]
    i, j = np.triu_indices(len(poses), 1)
    return np.array([segments[a].distance(segments[b]) for a, b in zip(i, j)]) - 2 * base.config.contact_radius


@pytest.mark.parametrize("n", [10, 30])
@pytest.mark.parametrize("name", ["random", "idle", "charge", "expert"])
def test_filtered_rollouts_never_touch(name, n):
    cycles = 40 if n == 30 else 60
    env = _env(n, cycles)
    worst = np.inf
    for seed in (1000, 1001):
        obs, _ = env.reset(seed=seed)
        policy = shielded(make_policy(name, env, seed), env)
        contacts = 0
        while env.agents:
            obs, _, _, _, infos = env.step(policy(obs))
            contacts += sum(i["new_contacts"] for i in infos.values())
            worst = min(worst, _clearances(env).min())
        assert contacts == 0 and env.unwrapped.swarm_metrics()["collisions"] == 0
    assert worst >= 0.0


@pytest.mark.parametrize("name", ["random", "charge", "expert"])
def test_filtered_unicycle_rollouts_never_touch(name):
    """Unicycles: the twist is filtered, the robots carry it out; their discs are in contact_radius."""
    env = _env(10, 60, embodiment="unicycle")
    worst = np.inf
    for seed in (1000, 1001):
        obs, _ = env.reset(seed=seed)
        policy = shielded(make_policy(name, env, seed), env)
        while env.agents:
            obs, *_ = env.step(policy(obs))
            worst = min(worst, _clearances(env).min())
        assert env.unwrapped.swarm_metrics()["collisions"] == 0
    assert worst >= 0.0


def test_unicycle_charge_without_the_filter_does_touch():
    env = _env(10, 60, embodiment="unicycle")
    obs, _ = env.reset(seed=1000)
    policy = make_policy("charge", env, 0)
    while env.agents:
        obs, *_ = env.step(policy(obs))
    assert env.unwrapped.swarm_metrics()["collisions"] > 0


def test_an_unknown_embodiment_is_refused_in_one_line():
    from barswarm_env import embodiments
    from tests.support import world_frame_bar

    embodiments.register(world_frame_bar.NAME, "tests.support.world_frame_bar")
    try:
        env = barswarm_v0.parallel_env(scenario="paper_simulation", embodiment=world_frame_bar.NAME, max_cycles=5)
        with pytest.raises(ValueError, match="embodiment='world_frame_bar' is invalid for SafetyFilter"):
            SafetyFilter(env)
    finally:
        embodiments.unregister(world_frame_bar.NAME)


def test_charge_without_the_filter_does_touch():
    """The adversary the rollout test uses does collide unfiltered: the test above can fail."""
    env = _env(10, 60)
    obs, _ = env.reset(seed=1000)
    policy = make_policy("charge", env, 0)
    while env.agents:
        obs, *_ = env.step(policy(obs))
    assert env.unwrapped.swarm_metrics()["collisions"] > 0


# ------------------------------------------------------------ minimal change
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_safe_action_is_returned_unchanged(backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env = barswarm_v0.parallel_env(scenario="paper_simulation", max_cycles=5)
    obs, _ = env.reset(seed=1000, options={"poses": [[3.0 * k, 0.0, 0.0] for k in range(10)]})  # 2.3 m gaps
    flt = SafetyFilter(env)
    stacked = np.stack(list(obs.values()))
    proposed = np.random.default_rng(0).uniform(-1, 1, (10, 3))
    out, step = flt(stacked, proposed)
    assert np.array_equal(out, proposed) and not step.intervened.any() and not step.change.any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_unsafe_action_changes_little_and_only_where_needed(backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env = barswarm_v0.parallel_env(scenario="paper_simulation", n_bars=2, max_cycles=5)
    # two parallel bars 0.1 m apart (clearance 0.06 m), side by side along y
    obs, _ = env.reset(seed=0, options={"poses": [[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]]})
    stacked = np.stack(list(obs.values()))
    proposed = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])  # bar 0 drives forward and sideways into bar 1
    out, step = SafetyFilter(env)(stacked, proposed)
    assert step.intervened.tolist() == [True, False] and np.array_equal(out[1], proposed[1])
    assert out[0, 0] == pytest.approx(1.0)  # the motion along the bar does not close the gap: kept
    assert 0.0 < out[0, 1] < 1.0  # the closing part is cut, not reversed


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_bar_is_filtered_from_its_own_observation_row(backend, monkeypatch):
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env = _env(10, 5)
    obs, _ = env.reset(seed=1001)
    stacked = np.stack(list(obs.values()))
    proposed = np.stack(list(make_policy("charge", env, 0)(obs).values()))
    out, _ = SafetyFilter(env)(stacked, proposed)
    other = stacked.copy()
    other[1:] = np.random.default_rng(1).permutation(other[1:])  # every other bar sees something else
    proposed2 = proposed.copy()
    proposed2[1:] = 0.0
    out2, _ = SafetyFilter(env)(other, proposed2)
    assert np.array_equal(out[0], out2[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_swarm_with_failed_bars_is_filtered_row_by_row(backend, monkeypatch):
    """Failed bars leave the dicts: each live bar gets the action it gets in the full swarm (decentralised)."""
    monkeypatch.setenv("BARSWARM_BACKEND", backend)
    env = _env(10, 60)
    obs, _ = env.reset(seed=1001)
    charge = make_policy("charge", env, 0)
    for _ in range(60):  # charge unfiltered until the filter has something to change
        proposed = charge(obs)
        full, full_step = SafetyFilter(env).filter_agents(obs, proposed)
        if full_step.intervened.any():
            break
        obs, *_ = env.step(proposed)
    assert full_step.intervened.any()  # the comparison is not vacuous
    live = {a: o for a, o in obs.items() if a not in ("bar_2", "bar_7")}
    part, step = SafetyFilter(env).filter_agents(live, {a: proposed[a] for a in live})
    assert list(part) == list(live) and len(step.intervened) == len(live)
    for k, a in enumerate(live):
        assert np.array_equal(part[a], full[a]), a
        assert step.intervened[k] == full_step.intervened[list(obs).index(a)]
    with pytest.raises(ValueError, match="bar_99"):
        SafetyFilter(env).filter_agents({"bar_99": obs["bar_0"]}, {"bar_99": proposed["bar_0"]})


def test_shielded_rollouts_with_failing_bars_never_touch():
    """Bars fail mid-episode and stay as still bodies; the filtered live bars keep clear of them too."""
    env = _env(10, 60, failure_step=5, failure_count=3)
    for seed in (1000, 1001):
        obs, _ = env.reset(seed=seed)
        policy = shielded(make_policy("charge", env, seed), env)
        worst = np.inf
        while env.agents:
            obs, *_ = env.step(policy(obs))
            worst = min(worst, _clearances(env).min())
        assert env.unwrapped.failed.sum() == 3
        assert env.unwrapped.swarm_metrics()["collisions"] == 0 and worst >= 0.0


# ------------------------------------------------------------------ errors
def test_bad_settings_and_uses_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="margin"):
        ShieldSettings(margin=-0.1)
    with pytest.raises(ValueError, match="rate"):
        ShieldSettings(rate=0.0)
    with pytest.raises(TypeError, match="qp_constraints"):
        ShieldSettings(qp_constraints=2.5)
    env = barswarm_v0.parallel_env(scenario="paper_simulation", max_cycles=5)
    with pytest.raises(TypeError, match="needs the env"):
        shielded(lambda obs: obs)
    with pytest.raises(TypeError, match="settings"):
        SafetyFilter(env, settings={"margin": 0.01})
    obs, _ = env.reset(seed=0)
    stacked, actions = np.stack(list(obs.values())), np.zeros((10, 3))
    for bad_obs, bad_actions in ((stacked[1:], actions[1:]), (stacked[:, :-1], actions), (stacked, actions[:, :2])):
        with pytest.raises(ValueError, match=r"needs \(10, \d+\) and \(10, 3\), one row per bar"):
            SafetyFilter(env)(bad_obs, bad_actions)


def test_orchard_trunks_are_kept_clear():
    """Trunks are constraints too (read through scenario_slices["trunks"]): the charge hits one unfiltered."""
    env = barswarm_v0.parallel_env(scenario="orchard_aggregate", max_cycles=100)
    for name, touches in (("charge", True), ("charge+shield", False)):
        obs, _ = env.reset(seed=1000)
        policy = make_policy(name, env, 0)
        while env.agents:
            obs, *_ = env.step(policy(obs))
        m = env.unwrapped.swarm_metrics()
        assert (m["static_collisions"] > 0) == touches
        if not touches:
            assert m["collisions"] == 0 and m["min_trunk_clearance"] >= 0.0


# --------------------------------------------------------- what it does not guarantee
def test_a_neighbour_without_a_slot_is_not_protected():
    """observed_neighbors=1: bar 0 observes bar 1 (nearest) only, and may drive into bar 2."""
    env = barswarm_v0.parallel_env(scenario="paper_simulation", n_bars=3, observed_neighbors=1, max_cycles=5)
    poses = [[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, -0.12, 0.0]]  # bar 2 is 0.12 m below, bar 1 0.1 m above
    obs, _ = env.reset(seed=0, options={"poses": poses})
    stacked = np.stack(list(obs.values()))
    proposed = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # bar 0 at full speed towards bar 2
    out, step = SafetyFilter(env)(stacked, proposed)
    assert not step.intervened[0] and np.array_equal(out[0], proposed[0])
    # with every neighbour observed the same action is cut
    env = barswarm_v0.parallel_env(scenario="paper_simulation", n_bars=3, observed_neighbors=2, max_cycles=5)
    obs, _ = env.reset(seed=0, options={"poses": poses})
    out, step = SafetyFilter(env)(np.stack(list(obs.values())), proposed)
    assert step.intervened[0] and out[0, 1] > -1.0


def test_shielded_env_filters_before_the_physics_and_reports_in_infos():
    from pettingzoo.test import parallel_api_test

    from baselines.safety import ShieldedEnv

    env = ShieldedEnv(_env(10, 60))
    obs, _ = env.reset(seed=1000)
    policy = make_policy("charge", env, 0)
    changed = 0
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs))
        changed += sum(i["shield_intervened"] for i in infos.values())
    assert env.unwrapped.swarm_metrics()["collisions"] == 0 and changed > 0
    parallel_api_test(ShieldedEnv(_env(10, 20)), num_cycles=20)
