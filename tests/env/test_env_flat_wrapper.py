"""The flat RL view: identical Box spaces, a decode/encode round trip, and a working episode."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import swarm_env
from swarm_env.wrappers import FlatParallelEnv


def _flat(**options):
    return FlatParallelEnv(swarm_env.parallel_env("toy", physics="kinematic", max_periods=20, **options))


def test_every_agent_has_the_same_box_spaces():
    env = _flat()
    first = env.possible_agents[0]
    for a in env.possible_agents:
        assert env.observation_space(a) == env.observation_space(first)
        assert env.action_space(a) == env.action_space(first)
    space = env.observation_space(first)
    assert space.shape[0] > 50 and space.low.min() == -1.0 and space.high.max() == 1.0


def test_flat_env_passes_the_parallel_api_test():
    parallel_api_test(_flat(), num_cycles=20)


def test_encode_then_decode_returns_the_action():
    env = _flat()
    env.reset(seed=0)
    inner = env.env
    for i, agent in enumerate(env.possible_agents):
        space = inner.action_space(agent)
        space.seed(i)
        action = space.sample()
        action["message"] = np.clip(action["message"], -1, 1)  # the flat view carries messages in [-1, 1]
        back = env.decode_action(agent, env.encode_action(agent, action))
        assert back["motion_mode"] == action["motion_mode"]
        assert np.array_equal(back["next_hop"], action["next_hop"])
        assert np.array_equal(back["set_rate"], action["set_rate"])
        for key in ("velocity_mps", "position_m", "tx_power_dbm", "message"):
            assert np.allclose(back[key], action[key], rtol=1e-5, atol=1e-4), key
        assert np.allclose(back["source_rate_bps"], action["source_rate_bps"], rtol=1e-4)


def test_decoding_maps_the_box_ends_to_the_field_bounds():
    env = _flat()
    env.reset(seed=0)
    agent = "A"
    dim = env.action_space(agent).shape[0]
    low, high = env.decode_action(agent, -np.ones(dim)), env.decode_action(agent, np.ones(dim))
    assert low["tx_power_dbm"][0] == pytest.approx(-20.0) and high["tx_power_dbm"][0] == pytest.approx(10.0)
    assert low["source_rate_bps"][0] == pytest.approx(1_000.0) and high["source_rate_bps"][0] == pytest.approx(250e3)
    assert np.allclose(low["velocity_mps"], -1.0) and np.allclose(high["velocity_mps"], 1.0)
