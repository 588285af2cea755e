"""What outside libraries do with barswarm, as docs/other-libraries.md states it.

These tests pin PettingZoo's and SuperSuit's behaviour on barswarm: if an upgrade changes it,
a test fails and the notes must be revised with it.
"""

import numpy as np
import pytest
from pettingzoo.utils.conversions import parallel_to_aec

from barswarm_env import barswarm_v0
from tests.support.optional import require

N_BARS, CYCLES = 3, 20


def aec_rewards_against_parallel(seed: int = 0):
    """Per bar: reward in ``aec.rewards`` right after its own step, the reward ``last()`` gives it at its next
    turn (and after the episode), and the parallel env's reward for the same joint action."""
    kwargs = dict(n_bars=N_BARS, max_cycles=CYCLES)
    aec, par = parallel_to_aec(barswarm_v0.parallel_env(**kwargs)), barswarm_v0.parallel_env(**kwargs)
    aec.reset(seed=seed)
    par.reset(seed=seed)
    rng = np.random.default_rng(seed)
    agents = list(aec.possible_agents)
    own_turn, next_turn, paid = ({a: [] for a in agents} for _ in range(3))
    actions, started = {}, set()
    for agent in aec.agent_iter():
        _, reward, term, trunc, _ = aec.last()
        if agent in started:
            next_turn[agent].append(reward)  # PettingZoo's AEC convention: the reward of the previous action
        started.add(agent)
        if term or trunc:
            aec.step(None)
            continue
        actions[agent] = rng.uniform(-1, 1, 3).astype(np.float32)
        aec.step(actions[agent])
        own_turn[agent].append(aec.rewards[agent])
        if len(actions) == len(agents):
            _, rewards, *_ = par.step(actions)
            for a in agents:
                paid[a].append(rewards[a])
            actions = {}
    return agents, own_turn, next_turn, paid


def test_parallel_to_aec_pays_every_bar_on_the_last_bars_turn():
    # Tianshou's PettingZooEnv gives each agent's transition the reward read right after that agent's own
    # step: through parallel_to_aec, every bar but the last reads 0 there.
    agents, own_turn, next_turn, paid = aec_rewards_against_parallel()
    for a in agents:
        assert len(own_turn[a]) == len(paid[a]) == CYCLES
        assert np.count_nonzero(paid[a]) == CYCLES  # every bar earns a reward at every step (complete topology)
    for a in agents[:-1]:
        assert np.count_nonzero(own_turn[a]) == 0
    np.testing.assert_array_equal(own_turn[agents[-1]], paid[agents[-1]])
    # read the AEC way, at the bar's next turn (last()), every bar gets its own reward
    for a in agents:
        np.testing.assert_array_equal(next_turn[a], paid[a])


def test_supersuit_black_death_never_ends_barswarm_episodes():
    supersuit = require("supersuit")
    env = supersuit.black_death_v3(barswarm_v0.parallel_env(n_bars=N_BARS, max_cycles=CYCLES))
    env.reset(seed=0)
    zero = np.zeros(3, dtype=np.float32)
    for _ in range(CYCLES):
        _, _, terminations, truncations, _ = env.step({a: zero for a in env.agents})
    # the episode is over (barswarm truncates every bar at max_cycles) ...
    assert env.unwrapped.agents == []
    # ... but black_death_v3 ends it only when termination AND truncation are set, which barswarm never does
    assert not any(terminations.values()) and not any(truncations.values()) and len(env.agents) == N_BARS
    with pytest.raises(ValueError, match="after the episode ended"):
        env.step({a: zero for a in env.agents})


def test_supersuit_normalize_obs_refuses_the_unbounded_observation_space():
    supersuit = require("supersuit")
    env = barswarm_v0.parallel_env(n_bars=N_BARS)
    space = env.observation_space("bar_0")
    assert not np.isfinite(space.low).all() and not np.isfinite(space.high).all()
    with pytest.raises(AssertionError, match="infinite bounds"):
        supersuit.normalize_obs_v0(env)
