"""The policy protocol, registry, runner, and the No Control and Best Response schemes."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import controllers
import swarm_env


def _env(name: str = "toy", periods: int = 20):
    return swarm_env.parallel_env(name, physics="kinematic", max_periods=periods)


def test_unknown_controller_lists_the_registered_names():
    with pytest.raises(ValueError, match=r"best_response.*no_control"):
        controllers.make_policies("mpc", _env())


def test_user_policies_register_and_run():
    class Silent:
        def reset(self, agent, spec):
            self.spec = spec

        def act(self, observation):
            return controllers.hover_action(self.spec, observation)

    controllers.register_policy("silent_test", Silent)
    env = _env(periods=5)
    trace = controllers.run_episode(env, controllers.make_policies("silent_test", env), seed=0)
    assert len(trace.snapshots) == 5 and len(trace.actions) == 5
    assert set(trace.act_time_s[0]) == set(env.possible_agents)
    with pytest.raises(ValueError, match="already registered"):
        controllers.register_policy("silent_test", Silent)


@pytest.mark.parametrize("scheme", ["no_control", "best_response"])
def test_actions_are_always_inside_the_action_space(scheme):
    env = _env("s5", periods=25)
    trace = controllers.run_episode(env, controllers.make_policies(scheme, env), seed=3)
    for actions in trace.actions:
        for agent, action in actions.items():
            assert env.action_space(agent).contains(
                {k: (np.asarray(v, dtype=env.action_space(agent)[k].dtype) if k != "motion_mode" else v)
                 for k, v in action.items()}
            ), agent


def test_no_control_keeps_its_fixed_parameters():
    env = _env(periods=10)
    trace = controllers.run_episode(env, controllers.make_policies("no_control", env), seed=0)
    first, last = trace.snapshots[0], trace.snapshots[-1]
    assert np.allclose(last.tx_power_w, (1e-5 + 1e-2) / 2.0)  # middle of [-20, 10] dBm = [0.01, 10] mW
    assert np.array_equal(first.routes, last.routes)
    assert np.allclose(last.source_rate_bps, 250e3 / 4)
    assert np.allclose(first.positions_m, last.positions_m)


def test_best_response_power_is_the_selfish_target_sinr_rule():
    env = _env(periods=3)
    obs, _ = env.reset(seed=0)
    policies = controllers.make_policies("best_response", env)
    spec = controllers.spec_for(env, "A")
    policies["A"].reset("A", spec)
    action = policies["A"].act(obs["A"])
    net, phys = obs["A"]["L3_network"], obs["A"]["L1_physical"]
    slot = int(np.flatnonzero(net["neighbor_id"] == action["next_hop"][0])[0])
    expected = np.clip(phys["tx_power_dbm"][0] + 14.0 - phys["sinr_out_db"][slot], -20.0, 10.0)
    assert action["tx_power_dbm"][0] == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("scheme", ["no_control", "best_response"])
def test_an_action_depends_only_on_the_observation(scheme):
    env = _env("s5", periods=10)
    policies = controllers.make_policies(scheme, env)
    trace = controllers.run_episode(env, policies, seed=1, max_steps=5)
    assert trace.snapshots
    obs = env._observations()
    agent = "R1"
    twin = copy.deepcopy(policies[agent])
    before = policies[agent].act(obs[agent])
    # perturb other nodes' true state (positions, queues, powers), not this node's observation
    world = env._world
    world.positions_m[world.scenario.index_of("R3")] += 3.0
    world.queues_bits[:, world.scenario.index_of("S2")] += 1e5
    world.tx_power_dbm[world.scenario.index_of("D1")] = -20.0
    after = twin.act(obs[agent])
    for key in before:
        assert np.array_equal(np.asarray(before[key]), np.asarray(after[key])), key
