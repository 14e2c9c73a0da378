"""Evaluation beside the baselines: same seeds, the return and throughput from the trace, a seeded random floor."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
from experiments.rl.envs import EnvSpec
from experiments.rl.evaluation import evaluate, format_table

SPEC = EnvSpec(scenario="toy", max_periods=10, message_size=8)


def test_returns_and_throughput_are_the_traces_sums_and_means():
    res = evaluate(SPEC, ["no_control", "random"], seeds=[3])
    env = SPEC.make()
    trace = controllers.run_episode(env, controllers.make_policies("no_control", env), seed=3)
    expected = sum(sum(r.values()) for r in trace.rewards)
    assert res["no_control"].returns == (pytest.approx(expected),)
    assert res["no_control"].mean_throughput_bps == pytest.approx(trace.network_throughput_bps().mean())
    assert res["random"].seeds == res["no_control"].seeds == (3,)
    table = format_table(res)
    assert table.splitlines()[1].split()[0] == "no_control" and "random" in table


def test_the_random_policy_is_seeded_and_its_actions_are_valid():
    first, again = (evaluate(SPEC, ["random"], seeds=[0, 1])["random"] for _ in range(2))
    assert first.returns == again.returns
    env = SPEC.make()
    from experiments.rl.evaluation import policies_for

    trace = controllers.run_episode(env, policies_for("random", env, seed=5), seed=0, max_steps=4)
    hops = [np.asarray(a["next_hop"]).tolist() for a in trace.actions[0].values()]
    assert len({tuple(h) for h in hops}) > 1  # agents draw different actions
    for actions in trace.actions:
        for agent, action in actions.items():
            space = env.action_space(agent)
            assert space.contains({k: (np.asarray(v, dtype=space[k].dtype) if k != "motion_mode" else v)
                                   for k, v in action.items()}), agent


def test_unknown_schemes_and_a_missing_model_are_named():
    with pytest.raises(ValueError, match=r"schemes: got \['mpc'\]"):
        evaluate(SPEC, ["mpc"], seeds=[0])
    with pytest.raises(ValueError, match="model"):
        evaluate(SPEC, ["rl"], seeds=[0])


def test_the_training_message_size_is_what_the_teachers_accept():
    from experiments.rl.envs import teacher_message_size

    size = teacher_message_size("s3", floor=8)
    for scheme in ("swarmcontrol", "jotp"):
        env = EnvSpec(scenario="s3", message_size=size).make()
        agent = env.possible_agents[0]
        policy = controllers.make_policies(scheme, env, scenario=env.scenario)[agent]
        policy.reset(agent, controllers.spec_for(env, agent))
    small = EnvSpec(scenario="s3", message_size=size - 1).make()
    with pytest.raises(ValueError, match="message_size"):
        controllers.make_policies("swarmcontrol", small, scenario=small.scenario)["S1"].reset(
            "S1", controllers.spec_for(small, "S1"))
    assert teacher_message_size("s3") == max(32, size)
