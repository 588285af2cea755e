"""The barrier-condition loss of behaviour cloning (training.sb3.barrier_loss, --bc-barrier-weight).

Oracles: the SafetyFilter's own decision on the same rows (it leaves a proposal unchanged exactly when
every one of its conditions holds there), its full list of conditions (``linear_constraints``, brute force
over all of them), and a hand-computed hinge.
"""

import re

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require

require("stable_baselines3")
torch = require("torch")

from barswarm_env import barswarm_v0, make_config  # noqa: E402
from baselines.safety.barrier import linear_constraints  # noqa: E402
from baselines.safety.filter import SafetyFilter  # noqa: E402
from tests.training.sb3.test_dagger import SIZED, tiny_args, tiny_model  # noqa: E402
from training.core.seeds import demo_seed_base  # noqa: E402
from training.sb3 import imitation  # noqa: E402
from training.sb3.barrier_loss import BarrierLoss, barrier_penalty, barrier_rows  # noqa: E402
from training.sb3.dagger import collect_visits, crowded_config, learner_actor  # noqa: E402
from training.sb3.imitation import collect_demonstrations, warm_start_groups  # noqa: E402

TOL = 1e-7  # slack below -TOL * max(1, |g|) is a violation (float32 storage of g and b)


def crowded_steps(n_steps=20, seed=5103):
    """(filter, [(obs, proposals)]) of a crowded 8-bar swarm under random proposals (many interventions)."""
    config = make_config(n_bars=8, spawn_size=1.6, spawn_gap=0.05, max_cycles=n_steps + 1)
    env = barswarm_v0.parallel_env(config=config)
    f = SafetyFilter(env)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = []
    for _ in range(n_steps):
        stacked = np.stack([obs[a] for a in env.possible_agents])
        proposal = rng.uniform(-1.0, 1.0, (config.n_bars, 3))
        steps.append((stacked, proposal))
        obs, *_ = env.step(dict(zip(env.possible_agents, proposal.astype(np.float32))))
    return f, steps


def first_solution(f, obs, proposal):
    """The filter's first QP solution (the lag evaluated at the proposal), before it re-evaluates the lag there."""
    v_prev = obs[:, f.layout.own_velocity]
    lag = f.actuator.lag(v_prev, proposal * f.scale)
    g, b = linear_constraints(f.barriers(obs), f.scale, v_prev, lag, f.config.dt, f.curvature)
    return np.clip(f._solve(proposal, g, b)[0], -1.0, 1.0)


def violated(g, b, x):
    slack = np.einsum("nmc,nc->nm", g, x) - b
    return np.any(slack < -TOL * np.maximum(1.0, np.linalg.norm(g, axis=-1)), axis=1)


def test_a_proposal_the_filter_keeps_meets_every_stored_condition_and_one_it_changes_breaks_one():
    f, steps = crowded_steps()
    kept = changed = 0
    for obs, proposal in steps:
        g, b = barrier_rows(f, obs, proposal, 6)
        x, step = f.filter_twist_numpy(obs, proposal)
        broken = violated(g.astype(float), b.astype(float), proposal)
        np.testing.assert_array_equal(broken, step.intervened)  # the filter's own decision, row by row
        kept, changed = kept + int(np.sum(~step.intervened)), changed + int(np.sum(step.intervened))
        # the filter's output meets the conditions stored at its first solution x1 (the filter re-evaluates the
        # lag there and solves again: its output holds every condition of that second solve)
        x1 = first_solution(f, obs, proposal)
        g_1, b_1 = barrier_rows(f, obs, x1, 6)
        assert not np.any(violated(g_1.astype(float), b_1.astype(float), x)[~step.fallback])
    assert kept > 0 and changed > 0  # both kinds of rows were checked


def test_relative_conditions_are_lowered_to_the_label_where_it_breaks_them():
    f, steps = crowded_steps()
    lowered = 0
    for obs, proposal in steps:
        g, b = barrier_rows(f, obs, proposal, 6)
        g_rel, b_rel = barrier_rows(f, obs, proposal, 6, relative=True)
        np.testing.assert_array_equal(g_rel, g)  # the same conditions, nearest to binding at the label
        at_label = np.einsum("nmc,nc->nm", g.astype(float), proposal)
        np.testing.assert_allclose(b_rel, np.minimum(b, at_label), rtol=1e-6, atol=1e-7)
        assert not np.any(violated(g_rel.astype(float), b_rel.astype(float), proposal))  # the label meets them all
        lowered += int(np.sum(b_rel < b))
    assert lowered > 0  # some labels broke a condition
    with pytest.raises(TypeError, match="relative=1 is invalid"):
        BarrierLoss(weight=1.0, relative=1).check()


def test_the_stored_conditions_are_the_filters_nearest_to_binding_padded_with_zeros():
    f, steps = crowded_steps(n_steps=2)
    obs, proposal = steps[-1]
    v_prev = obs[:, f.layout.own_velocity]
    lag = f.actuator.lag(v_prev, proposal * f.scale)
    g_all, b_all = linear_constraints(f.barriers(obs), f.scale, v_prev, lag, f.config.dt, f.curvature)
    norm = np.linalg.norm(g_all, axis=-1)
    present = norm > 0
    slack = np.einsum("nkc,nc->nk", g_all, proposal) - b_all
    distance = np.where(present, slack / np.where(present, norm, 1), np.inf)
    m = 5
    g, b = barrier_rows(f, obs, proposal, m)
    assert g.shape == (len(obs), m, 3) and b.shape == (len(obs), m) and g.dtype == np.float32
    for i in range(len(obs)):  # brute force per bar: the m smallest distances among its present conditions
        want = np.sort(distance[i][present[i]])[:m]
        got_norm = np.linalg.norm(g[i], axis=-1)
        got = (g[i] @ proposal[i] - b[i])[got_norm > 0] / got_norm[got_norm > 0]
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
        assert np.all(g[i][got_norm == 0] == 0) and np.all(b[i][got_norm == 0] == 0)
    wide = barrier_rows(f, obs, proposal, g_all.shape[1] + 7)[0]  # more than there are: the rest is padding
    assert np.all(wide[:, g_all.shape[1] :] == 0)


def test_the_hinge_against_a_hand_computed_row():
    g = torch.tensor([[[1.0, 2.0, 0.0], [0.0, 0.0, 0.0]]])  # one row: one condition and one padded slot
    b = torch.tensor([[0.5, 0.0]])
    a = torch.tensor([[0.1, 0.1, 0.0]])  # g . a = 0.3: short of b by 0.2, |g|^2 = 5
    torch.testing.assert_close(barrier_penalty(a, g, b, 0.0), torch.tensor([0.2**2 / 5]))
    torch.testing.assert_close(barrier_penalty(a, g, b, 0.1), torch.tensor([0.3**2 / 5]))  # padding stays 0
    assert float(barrier_penalty(torch.tensor([[0.5, 0.1, 0.0]]), g, b, 0.0)) == 0.0  # g . a = 0.7 >= 0.5
    # the action is clipped to the box first: (3, -1) executes as (1, -1), g . a = -1, short by 1.5 (unclipped
    # it would meet the condition, g . a = 1) ...
    torch.testing.assert_close(barrier_penalty(torch.tensor([[3.0, -1.0, 0.0]]), g, b, 0.0), torch.tensor([0.45]))
    # ... and -3.0 as -1.0: g . a = -1 - 1 = -2, short by 2.5
    torch.testing.assert_close(barrier_penalty(torch.tensor([[-3.0, -0.5, 0.0]]), g, b, 0.0), torch.tensor([1.25]))


def test_demonstrations_record_the_conditions_and_the_warm_start_fits_them(monkeypatch):
    torch.set_num_threads(1)
    model, configs = tiny_model(tiny_args())
    loss = BarrierLoss(weight=50.0)
    demos = collect_demonstrations(configs[1], 2, demo_seed_base(0), barrier=loss)
    assert demos.barrier_g.shape == (len(demos), loss.constraints, 3) and demos.barrier_b.shape == (len(demos), 6)
    mask = demos.thin_mask(5)
    np.testing.assert_array_equal(demos.thin(5).barrier_g, demos.barrier_g[mask])
    assert collect_demonstrations(configs[1], 2, demo_seed_base(0)).barrier_g is None  # off by default
    # the first step's rows are the reset's: their conditions are the env's SafetyFilter's at the labels
    env = barswarm_v0.parallel_env(config=configs[1])
    env.reset(seed=demo_seed_base(0))
    n = configs[1].n_bars
    g0, b0 = barrier_rows(SafetyFilter(env), demos.obs[:n], demos.actions[:n], loss.constraints)
    np.testing.assert_allclose(demos.barrier_g[:n], g0, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(demos.barrier_b[:n], b0, rtol=1e-5, atol=1e-7)

    groups = imitation.collect_sized_demonstrations(configs, 2, demo_seed_base(0), barrier=loss)
    seen = {}
    real = imitation.behaviour_clone

    def spy(*args, **kwargs):
        seen.update(kwargs, n=len(args[1]))
        return real(*args, **kwargs)

    monkeypatch.setattr(imitation, "behaviour_clone", spy)
    train_g = np.concatenate([g.demos.split(0.2)[0].barrier_g for g in groups])
    report = warm_start_groups(model, groups, epochs=1, batch_size=64, value_epochs=0, barrier=loss)
    assert seen["barrier"] == loss and seen["n"] == len(train_g)
    np.testing.assert_array_equal(seen["train_barrier"][0], train_g)
    assert report.val_barrier_before >= 0 and report.val_barrier_after >= 0
    with pytest.raises(ValueError, match="weight=-1 is invalid"):
        warm_start_groups(model, groups, epochs=1, value_epochs=0, barrier=BarrierLoss(weight=-1))
    plain = imitation.collect_sized_demonstrations(configs, 2, demo_seed_base(0))
    with pytest.raises(ValueError, match="recorded no barrier conditions"):
        warm_start_groups(model, plain, epochs=1, value_epochs=0, barrier=loss)
    # DAgger's visits record them too
    visits = collect_visits(configs[0], learner_actor(model), 0.5, 2, 7, barrier=loss)
    assert visits.group.demos.barrier_g.shape == (len(visits.group.demos), 6, 3)


def test_the_barrier_weight_changes_the_fit_towards_the_conditions():
    torch.set_num_threads(1)
    _, configs = tiny_model(tiny_args())
    loss = BarrierLoss(weight=100.0, margin=0.1)  # a wide margin: the conditions bind in 20 steps
    crowded = crowded_config(configs[1], 0.3)  # the same observation width, bars close enough to bind
    demos = collect_demonstrations(crowded, 2, demo_seed_base(0), barrier=loss)
    conditions = (demos.barrier_g, demos.barrier_b)
    fits = []
    for barrier in (None, loss):
        torch.manual_seed(0)
        model, _ = tiny_model(tiny_args())
        report = imitation.behaviour_clone(
            model.policy, demos.obs, demos.actions, demos.obs, demos.actions, epochs=20, batch_size=32,
            barrier=barrier, train_barrier=conditions, val_barrier=conditions,
        )  # fmt: skip
        fits.append(imitation.barrier_mean(model.policy, demos.obs, *conditions, loss.margin))
        if barrier is not None:
            assert report.val_barrier_after == pytest.approx(fits[-1])
    assert fits[1] < 0.8 * fits[0]  # the hinge lowered the violations the plain fit leaves


def test_sizes_left_out_of_the_barrier_loss_record_no_conditions_and_the_named_ones_the_full_recording():
    torch.set_num_threads(1)
    model, configs = tiny_model(tiny_args())
    every, some = BarrierLoss(weight=50.0), BarrierLoss(weight=50.0, sizes=(configs[1].n_bars,))
    assert (every.applies_to(3), some.applies_to(3), some.applies_to(4)) == (True, False, True)
    full = imitation.collect_sized_demonstrations(configs, 2, demo_seed_base(0), barrier=every)
    part = imitation.collect_sized_demonstrations(configs, 2, demo_seed_base(0), barrier=some)
    # the same rollouts; the named size's conditions are those of the loss on every size
    for f, p in zip(full, part):
        np.testing.assert_array_equal(p.demos.obs, f.demos.obs)
        np.testing.assert_array_equal(p.demos.actions, f.demos.actions)
    np.testing.assert_array_equal(part[1].demos.barrier_g, full[1].demos.barrier_g)
    np.testing.assert_array_equal(part[1].demos.barrier_b, full[1].demos.barrier_b)
    assert np.abs(full[0].demos.barrier_g).sum() > 0  # the 3-bar rows do have conditions ...
    g, b = part[0].demos.barrier_g, part[0].demos.barrier_b  # ... which the loss on size 4 only leaves out
    assert g.shape == full[0].demos.barrier_g.shape and not g.any() and not b.any()
    actions = torch.as_tensor(np.random.default_rng(0).uniform(-3, 3, (len(g), 3)), dtype=torch.float32)
    assert not barrier_penalty(actions, torch.as_tensor(g), torch.as_tensor(b), 0.1).any()  # nothing to keep
    # DAgger's visits of a crowded copy (as many bars) follow its size
    crowded = [crowded_config(c, 0.5) for c in configs]
    actor = learner_actor(model)
    named = collect_visits(crowded[1], actor, 0.5, 2, 7, barrier=some).group.demos
    reference = collect_visits(crowded[1], actor, 0.5, 2, 7, barrier=every).group.demos
    np.testing.assert_array_equal(named.barrier_g, reference.barrier_g)
    assert not collect_visits(crowded[0], actor, 0.5, 2, 7, barrier=some).group.demos.barrier_g.any()


@pytest.mark.parametrize(
    "sizes, error, message",
    [
        ((1,), ValueError, "every size must be an int >= 2, got 1"),
        ((4, 4), ValueError, "every size at most once"),
        ((True,), ValueError, "every size must be an int >= 2, got True"),
        ([4], TypeError, "must be a tuple of swarm sizes"),
    ],
)
def test_bad_barrier_sizes_are_refused(sizes, error, message):
    with pytest.raises(error, match=re.escape(f"sizes={sizes!r} is invalid: ") + ".*" + re.escape(message)):
        BarrierLoss(weight=1.0, sizes=sizes).check()


@pytest.mark.parametrize(
    "args, message",
    [
        ([*SIZED, "--bc-barrier-weight", "-1"], "--bc-barrier-weight=-1.0 is invalid: must be >= 0 (0: off)"),
        ([*SIZED, "--bc-barrier-weight", "1", "--bc-barrier-margin", "-0.1"], "--bc-barrier-margin=-0.1 is invalid"),
        ([*SIZED, "--bc-barrier-margin", "0.01"], "--bc-barrier-margin=0.01 needs --bc-barrier-weight > 0"),
        ([*SIZED, "--bc-barrier-relative"], "--bc-barrier-relative needs --bc-barrier-weight > 0"),
        (["--bc-barrier-weight", "3"], "--bc-barrier-weight=3.0 needs --bc-warmstart"),
        (
            ["--bc-warmstart", "2", "--bc-barrier-weight", "3", "--env", "embodiment=unicycle"],
            "--bc-barrier-weight=3.0 is invalid with embodiment='unicycle'",
        ),
        ([*SIZED, "--bc-barrier-sizes", "4"], "--bc-barrier-sizes 4 needs --bc-barrier-weight > 0"),
        (
            [*SIZED, "--bc-barrier-weight", "3", "--bc-barrier-sizes", "5"],
            "--bc-barrier-sizes: N=5 is invalid: it is not one of --sizes 3 4",
        ),
        (
            [*SIZED, "--bc-barrier-weight", "3", "--bc-barrier-sizes", "4", "4"],
            "--bc-barrier-sizes=(4, 4) is invalid: every size at most once",
        ),
        (
            ["--bc-warmstart", "2", "--bc-barrier-weight", "3", "--bc-barrier-sizes", "10"],
            "--bc-barrier-sizes: N=10 is invalid: it is not one of --sizes (none given: it needs --sizes)",
        ),
    ],
)
def test_bad_barrier_options_are_one_line_errors(args, message, tmp_path, capsys):
    proc = run_train(*args, "--out", str(tmp_path / "run"), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
