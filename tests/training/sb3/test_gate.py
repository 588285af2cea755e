"""The learned gate on the set policy's action (training.sb3.gate, ``training.train --set-gate``).

Oracles: the gated mean written out in numpy from the saved weights (the DeepSets head of
``test_set_policy.numpy_mean``, the closing rates from shapely's nearest points of the two
centrelines, psi and the min over present slots by hand); SB3's Gaussian log-density recomputed
from the gated mean; the records of runs without the gate (they must rebuild exactly as before).
"""

import json

import numpy as np
import pytest

from tests.support.in_process import run_train
from tests.support.optional import require
from tests.support.tampered_run import assert_a_record_without_is_refused

require("stable_baselines3")
torch = require("torch")

from shapely.ops import nearest_points  # noqa: E402
from stable_baselines3.common.policies import ActorCriticPolicy  # noqa: E402

from barswarm_env import barswarm_v0  # noqa: E402
from barswarm_env.observations import NEIGHBOR, ObservationLayout  # noqa: E402
from barswarm_env.sizing import sized_kwargs  # noqa: E402
from tests.support.shapely_oracle import bar_segment  # noqa: E402
from tests.training.sb3.test_set_policy import (  # noqa: E402
    TINY,
    _stack,
    _train,
    assert_slot_order_and_padding_do_not_matter,
    numpy_mean,
)
from training import load_policy  # noqa: E402
from training.pretrained_policy import PRETRAINED_SET_DIR  # noqa: E402
from training.sb3.gate import INIT_BIAS, GatedSetPolicy, GateNet  # noqa: E402
from training.sb3.pair_features import BOUNDED_CLEARANCE_SCALE, INVERSE_CLEARANCE_FLOOR  # noqa: E402
from training.sb3.policy import rebuilt_policy_kwargs, recorded_policy_class  # noqa: E402


@pytest.fixture(scope="module")
def gate_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gate") / "run"
    proc = _train(*TINY, "--set-gate", "--bc-warmstart", "2", "--bc-epochs", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _gated(run, env):
    """The run's policy on ``env``, psi's weights drawn at random (so that g differs between rows and slots)."""
    policy = load_policy(run, env=env, all_slots=True)  # the network's own action on every slot
    gen = torch.Generator().manual_seed(5000)
    with torch.no_grad():
        for p in policy.model.policy.gate_net.parameters():
            p.copy_(torch.randn(p.shape, generator=gen))
        policy.model.policy.gate_net.net[-1].bias.fill_(-1.0)
    return policy


def _numpy_rate(h_i, rel, sin, cos, h_j):
    """Gradient of the centreline distance in the own pose, from shapely's nearest points."""
    own = bar_segment(np.zeros(3), h_i)
    other = bar_segment(np.array([*rel, np.arctan2(sin, cos)]), h_j)
    p, q = (np.array(pt.coords[0]) for pt in nearest_points(own, other))
    n = (q - p) / np.linalg.norm(q - p)
    return np.array([-n[0], -n[1], -n[1] * p[0]])  # p[0] = s h_i: the own closest point's place on the bar


def _numpy_pair(names, config):
    """The encoder's pair features (``training.sb3.pair_features``) written out, or None without any."""
    if not names:
        return None
    r, s = config.contact_radius, BOUNDED_CLEARANCE_SCALE

    def features(distance):
        c = distance - 2 * r
        values = {
            "clearance": c,
            "inverse_clearance": 1 / np.maximum(c, INVERSE_CLEARANCE_FLOOR),
            "bounded_inverse_clearance": s / (s + np.maximum(c, 0.0)),
        }
        return np.concatenate([values[name] for name in names], axis=-1)

    return features


def numpy_gated_actions(policy, obs, config, record):
    """The deterministic action of a gated run written out in numpy: clip(a g) with g by hand."""
    own_size, pooling = record["own_size"], record["pooling"]
    a = numpy_mean(policy.model, obs, own_size, pooling, pair=_numpy_pair(record.get("pair_features", []), config))
    gates = numpy_slot_gates(policy, obs, a, config, own_size).min(axis=1, initial=1.0)
    return np.clip(a * gates[:, None], -1.0, 1.0), gates


def numpy_slot_gates(policy, obs, a, config, own_size):
    """sigmoid(psi(x_k)) per row and slot (1 for an absent slot) for proposals ``a``, written out in numpy."""
    sd = {k: v.detach().numpy().astype(np.float64) for k, v in policy.model.policy.gate_net.state_dict().items()}
    scale = np.array([config.max_speed, config.max_speed, config.max_turn_rate])
    r, s = config.contact_radius, BOUNDED_CLEARANCE_SCALE
    obs = np.asarray(obs, dtype=np.float64)
    slots = obs[:, own_size:].reshape(len(obs), -1, NEIGHBOR.size)
    gates = np.ones(slots.shape[:2])
    for row in range(len(obs)):
        v = np.clip(a[row], -1.0, 1.0) * scale
        h_i = obs[row, ObservationLayout.own_half_length][0]
        for k, slot in enumerate(slots[row]):
            if slot[NEIGHBOR.present][0] <= 0.5:
                continue
            sin, cos = slot[NEIGHBOR.rel_orientation]
            rate = _numpy_rate(h_i, slot[NEIGHBOR.rel_position], sin, cos, slot[NEIGHBOR.half_length][0])
            c = slot[NEIGHBOR.distance][0] - 2 * r
            closing = -rate @ v
            x = np.array([c, s / (s + max(c, 0.0)), closing, closing / max(c, INVERSE_CLEARANCE_FLOOR)])
            n_layers = len(sd) // 2
            for i in range(n_layers):
                x = x @ sd[f"net.{2 * i}.weight"].T + sd[f"net.{2 * i}.bias"]
                if i < n_layers - 1:
                    x = np.maximum(x, 0.0)
            gates[row, k] = 1 / (1 + np.exp(-x[0]))
    return gates


def test_slot_gates_are_the_numpy_oracle_per_slot_and_one_for_absent_slots(gate_run):
    """``slot_gates`` (what ``training.gate_probe`` reads) per slot, some slots absent; its min is ``gate``."""
    env = barswarm_v0.parallel_env(**sized_kwargs(30))
    policy = _gated(gate_run, env)
    pol, own_size = policy.model.policy, env.unwrapped.obs_layout.own_size
    obs, _ = env.reset(seed=5001)
    stacked = _stack(obs, env.possible_agents).copy()
    slots = stacked[:, own_size:].reshape(len(stacked), -1, NEIGHBOR.size)
    slots[::2, -3:, NEIGHBOR.present] = 0.0  # the last three slots of every other bar absent
    stacked[:, own_size:] = slots.reshape(len(stacked), -1)
    head = np.random.default_rng(5001).uniform(-1.5, 1.5, (len(stacked), 3))  # proposals beyond the box too
    with torch.no_grad():
        per_slot, x = pol.slot_gates(torch.as_tensor(stacked), torch.as_tensor(head, dtype=torch.float32))
        g = pol.gate(torch.as_tensor(stacked), torch.as_tensor(head, dtype=torch.float32))
    expected = numpy_slot_gates(policy, stacked, head, env.unwrapped.config, own_size)
    assert x.shape == (*expected.shape, 4) and np.ptp(expected) > 0.01
    # float32 against float64: closing / clearance amplifies rounding near contact
    np.testing.assert_allclose(per_slot.squeeze(-1).numpy(), expected, rtol=1e-3)
    assert (per_slot[::2, -3:] == 1.0).all()
    np.testing.assert_array_equal(g.numpy(), per_slot.amin(dim=1).numpy())


@pytest.mark.parametrize("env_kwargs", [{"n_bars": 4, "max_cycles": 30}, sized_kwargs(30)])
def test_the_gated_mean_is_the_numpy_oracle_at_any_size(gate_run, env_kwargs):
    env = barswarm_v0.parallel_env(**env_kwargs)
    policy = _gated(gate_run, env)
    assert isinstance(policy.model.policy, GatedSetPolicy)
    obs, _ = env.reset(seed=5001)
    stacked = _stack(obs, env.possible_agents)
    record = json.loads((gate_run / "config.json").read_text())["policy"]
    expected, gates = numpy_gated_actions(policy, stacked, env.unwrapped.config, record)
    assert gates.min() < 0.9 and np.ptp(gates) > 0.01  # the gate acts, and differently per bar
    np.testing.assert_allclose(_stack(policy(obs), env.possible_agents), expected, atol=1e-5)


def test_permuting_present_slots_and_padding_leave_the_gated_action_unchanged(gate_run):
    env = barswarm_v0.parallel_env(n_bars=10, max_cycles=30)
    assert_slot_order_and_padding_do_not_matter(_gated(gate_run, env), env, seed=5002)


def test_with_no_present_slot_the_gate_is_one_and_the_mean_is_the_heads(gate_run):
    env = barswarm_v0.parallel_env(n_bars=4, max_cycles=30)
    pol = _gated(gate_run, env).model.policy
    obs, _ = env.reset(seed=5000)
    stacked = torch.as_tensor(_stack(obs, env.possible_agents))
    absent = stacked.clone().reshape(len(stacked), -1)
    slots = pol.features_extractor.slots(absent)
    slots[..., NEIGHBOR.present] = 0.0  # every slot absent, garbage left in the other fields
    head = pol.action_net(pol.mlp_extractor.forward_actor(pol.extract_features(absent)))
    with torch.no_grad():
        assert torch.equal(pol.gate(absent, head), torch.ones(len(absent), 1))
        assert torch.equal(pol.get_distribution(absent).distribution.mean, head)
        no_slots = stacked[:, : env.unwrapped.obs_layout.own_size]  # zero slots at all
        assert torch.equal(pol.gate(no_slots, head), torch.ones(len(absent), 1))


def test_the_gate_starts_near_one_and_gradients_reach_psi_and_the_head(gate_run):
    psi = GateNet()
    x = torch.randn(7, 5, 4) * 10
    np.testing.assert_allclose(torch.sigmoid(psi(x)).detach().numpy(), 1 / (1 + np.exp(-INIT_BIAS)), rtol=1e-6)
    env = barswarm_v0.parallel_env(n_bars=10, max_cycles=30)
    pol = _gated(gate_run, env).model.policy
    obs, _ = env.reset(seed=5000)
    mean = pol.get_distribution(torch.as_tensor(_stack(obs, env.possible_agents))).distribution.mean
    (mean**2).sum().backward()
    assert pol.gate_net.net[0].weight.grad.abs().sum() > 0 and pol.gate_net.net[-1].weight.grad.abs().sum() > 0
    assert pol.action_net.weight.grad.abs().sum() > 0


def test_ppo_log_probs_and_predict_see_the_gated_mean(gate_run):
    env = barswarm_v0.parallel_env(n_bars=10, max_cycles=30)
    pol = _gated(gate_run, env).model.policy
    obs, _ = env.reset(seed=5001)
    tensor = torch.as_tensor(_stack(obs, env.possible_agents))
    with torch.no_grad():
        head = pol.action_net(pol.mlp_extractor.forward_actor(pol.extract_features(tensor)))
        gated = head * pol.gate(tensor, head)
        assert not torch.allclose(gated, head)
        actions = torch.zeros_like(gated) + 0.1
        _, log_prob, _ = pol.evaluate_actions(tensor, actions)
        by_hand = torch.distributions.Normal(gated, pol.log_std.exp()).log_prob(actions).sum(-1)
        torch.testing.assert_close(log_prob, by_hand)
        deterministic, _, _ = pol(tensor, deterministic=True)
        torch.testing.assert_close(deterministic, gated)
        torch.testing.assert_close(pol._predict(tensor, deterministic=True), gated)


def test_the_run_records_the_gate_and_a_config_that_drops_it_is_refused(gate_run, tmp_path):
    cfg = json.loads((gate_run / "config.json").read_text())
    env_cfg = barswarm_v0.parallel_env(**{k: cfg["env"][k] for k in ("n_bars", "max_cycles")}).unwrapped.config
    assert cfg["policy"]["gate"] == {
        "velocity_scale": [env_cfg.max_speed, env_cfg.max_speed, env_cfg.max_turn_rate],
        "contact_radius": env_cfg.contact_radius,
        "hidden": [16],
    }
    assert cfg["hyperparameters"]["policy_kwargs"]["gate"] == cfg["policy"]["gate"]
    assert_a_record_without_is_refused(gate_run, tmp_path, ["gate"], match="gate")


def test_a_run_without_the_gate_records_and_rebuilds_as_before():
    cfg = json.loads((PRETRAINED_SET_DIR / "config.json").read_text())
    if "gate" in cfg["policy"]:  # the shipped policy is gated: check the record of an older run instead
        cfg["policy"] = {k: v for k, v in cfg["policy"].items() if k != "gate"}
    assert "gate" not in rebuilt_policy_kwargs(cfg)
    from stable_baselines3 import PPO

    assert recorded_policy_class(PPO, cfg) is ActorCriticPolicy


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--policy", "mlp", "--sizes"), "--set-gate needs --policy set and --algo ppo"),
        (("--algo", "sac"), "--set-gate needs --policy set and --algo ppo"),
        (("--env", "embodiment=unicycle"), "--set-gate: embodiment='unicycle' is invalid"),
    ],
)
def test_cli_misuse_of_the_gate_is_one_line(tmp_path, extra, message, capsys):
    out = tmp_path / "run"
    args = list(TINY)
    if extra[:2] == ("--policy", "mlp"):  # an MLP: no --sizes
        cut = args.index("--sizes")
        args = [*args[:cut], *args[cut + 3 :], "--policy", "mlp"]
        extra = ()
    proc = run_train(*args, *extra, "--set-gate", "--out", str(out), capsys=capsys)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()


def test_init_from_a_gated_run_needs_the_gate(gate_run, tmp_path):
    out = tmp_path / "run"
    proc = _train(*TINY, "--init-from", str(gate_run), "--out", str(out))
    assert proc.returncode == 2
    assert "gate" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()
