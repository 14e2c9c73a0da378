"""PettingZoo's own conformance tests, for both flight backends."""

from __future__ import annotations

import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import swarm_env

BACKENDS = ("kinematic", "pybullet")


@pytest.mark.parametrize("physics", BACKENDS)
def test_parallel_api(physics):
    env = swarm_env.parallel_env("toy", physics=physics, max_periods=30)
    parallel_api_test(env, num_cycles=30)


@pytest.mark.parametrize("physics", BACKENDS)
def test_aec_api_through_parallel_to_aec(physics):
    env = parallel_to_aec(swarm_env.parallel_env("toy", physics=physics, max_periods=20))
    api_test(env, num_cycles=20)


@pytest.mark.parametrize("physics", BACKENDS)
def test_seed(physics, make_env_module):
    mod = make_env_module(physics)
    seed_test(lambda: mod.env(max_periods=20), num_cycles=10)
    parallel_seed_test(lambda: mod.parallel_env(max_periods=20), num_cycles=10)


@pytest.mark.parametrize("physics", BACKENDS)
def test_max_cycles(physics, make_env_module):
    max_cycles_test(make_env_module(physics))


@pytest.mark.parametrize("physics", BACKENDS)
def test_render_rgb_array(physics):
    render_test(lambda render_mode: swarm_env.env("toy", physics=physics, render_mode=render_mode, max_periods=5),
                custom_tests={})


def test_default_scenario_and_physics_run():
    env = swarm_env.parallel_env(max_periods=2)
    assert env.scenario.name == "s1"
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents)
    env.close()
