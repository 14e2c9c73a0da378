"""The local RL view a controller builds from its own Dict observation equals the view's, localized."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.rl_local import LocalRLView, local_mask, localize


@pytest.mark.parametrize(("scenario", "messages"), [("toy", "on"), ("s3", "on"), ("toy", "zeroed")])
def test_local_view_from_the_dict_observation_equals_the_localized_rl_view(scenario, messages):
    env = swarm_env.rl_env(scenario, max_periods=12, messages=messages)
    obs, _ = env.reset(seed=3)
    env.action_space(env.possible_agents[0]).seed(3)
    views = {a: LocalRLView(controllers.spec_for(env.env, a), env.layout, env.power_step_db, env.rate_step_octaves,
                            messages) for a in env.possible_agents}
    steps = 0
    while env.agents:
        inner = env.env._observations()  # the Dict observations the RL view was cut from
        for a in env.agents:
            vec, mask = views[a].observe(inner[a])
            want = localize(obs[a]["observation"], env.layout)
            np.testing.assert_allclose(vec, want, atol=1e-6, err_msg=f"{scenario} step {steps} agent {a}")
            np.testing.assert_array_equal(mask, local_mask(want, env.layout))
            # the local mask holds the view's (the view adds the loop rule, which needs others' routes)
            assert not np.any(obs[a]["action_mask"] & ~mask.astype(bool))
        actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
        for a, act in actions.items():  # the same RL action maps to the same Dict action
            views[a].observe(inner[a])
            mine = views[a].dict_action(inner[a], act["continuous"], act["discrete"], obs[a]["action_mask"])
            theirs = env.dict_action(a, act)
            for key in ("next_hop", "tx_power_dbm", "set_rate", "motion_mode", "velocity_mps", "message"):
                np.testing.assert_allclose(np.asarray(mine[key], dtype=float), np.asarray(theirs[key], dtype=float),
                                           rtol=1e-6, err_msg=f"{key} of {a} at step {steps}")
            assert messages == "on" or not np.any(mine["message"])
            set_rate = np.asarray(theirs["set_rate"]) > 0
            np.testing.assert_allclose(mine["source_rate_bps"][set_rate], theirs["source_rate_bps"][set_rate])
        obs, *_ = env.step(actions)
        steps += 1
    assert steps == 12


@pytest.mark.parametrize("scenario", ["toy_fdm", "s3", "s3_fdm"])
def test_the_local_next_hop_mask_of_the_view_is_the_mask_a_controller_computes(scenario):
    env = swarm_env.rl_env(scenario, max_periods=15, next_hop_mask="local")
    obs, _ = env.reset(seed=5)
    env.action_space(env.possible_agents[0]).seed(5)
    views = {a: LocalRLView(controllers.spec_for(env.env, a), env.layout, env.power_step_db, env.rate_step_octaves)
             for a in env.possible_agents}
    allowed_hops = 0
    while env.agents:
        inner = env.env._observations()
        for a in env.agents:
            _, mask = views[a].observe(inner[a])
            np.testing.assert_array_equal(obs[a]["action_mask"], mask)
            allowed_hops += int(mask[:, :-1].sum())
        actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
        for a, act in actions.items():  # every masked-in choice is carried out, none is clipped to keep
            views[a].observe(inner[a])
            mine = views[a].dict_action(inner[a], act["continuous"], act["discrete"], obs[a]["action_mask"])
            np.testing.assert_array_equal(mine["next_hop"], env.dict_action(a, act)["next_hop"])
        obs, *_ = env.step(actions)
    assert allowed_hops > 0
