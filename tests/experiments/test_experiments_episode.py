"""One run: session stops, live objective switches, budgets and the scale study's pruning."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.base import spec_for
from experiments.episode import (
    DEFAULT_MESSAGE_SIZE,
    build_scenario,
    default_layers,
    execute,
    make_env,
    required_message_size,
)
from experiments.events import ObjectiveSwitch, run_with_events
from experiments.spec import RunSpec
from experiments.studies import scale


@pytest.mark.parametrize("scenario", ["s3", "s5"])
def test_message_size_is_the_smallest_that_swarmcontrol_accepts(scenario):
    spec = RunSpec(study="t", scenario=scenario, controller="swarmcontrol", seed=0, periods=1)
    sc = build_scenario(spec)
    size = required_message_size(spec, make_env(spec, sc, DEFAULT_MESSAGE_SIZE))

    def resets(message_size: int) -> bool:
        env = make_env(spec, sc, message_size)
        agent = env.possible_agents[0]
        policy = controllers.make_policies("swarmcontrol", env, scenario=env.scenario)[agent]
        try:
            policy.reset(agent, spec_for(env, agent))
        except ValueError:
            return False
        return True

    assert resets(size) and not resets(size - 1)


def test_session_stop_and_layers():
    spec = RunSpec(study="t", scenario="s1", controller="no_control", seed=0, periods=5, stop_session=0, stop_s=2.0)
    sc = build_scenario(spec)
    assert sc.sessions[0].stop_s == 2.0 and sc.sessions[1].stop_s is None
    assert default_layers(sc) == ("physical", "network", "transport")  # s1: hold mode
    assert "motion" in default_layers(swarm_env.scenarios.get("s5"))  # s5: relays fly
    # the FDM world: sub-bands are a per-transmitter choice, so SwarmControl opts in the MAC layer
    assert default_layers(swarm_env.scenarios.get("s3_fdm")) == ("mac", "physical", "network", "transport")
    record = execute(RunSpec(study="t", scenario="s1", controller="best_response", seed=0, periods=5,
                             stop_session=0, stop_s=2.0, detail=True))
    active = np.array(record["detail"]["session_active"])
    assert active[:, 1].all() and not active[3:, 0].any()


def test_live_switch_reprograms_every_node():
    env = swarm_env.parallel_env("toy", physics="kinematic", max_periods=6, message_size=64)
    policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario)
    from decomposition.directive import Directive

    directive = Directive(objective="min_power", layers=("physical", "transport"), constraints={"min_sinr_db": 0.0})
    trace, log = run_with_events(env, policies, seed=0, events=[ObjectiveSwitch(3, "min_power", directive)])
    assert [s.objective for s in trace.snapshots] == ["max_log_rate"] * 3 + ["min_power"] * 3
    assert log[0]["reprogrammed_nodes"] == len(env.possible_agents) and log[0]["reconfig_wall_s"] > 0
    assert all(p.directive.objective == "min_power" for p in policies.values())


def test_budget_stops_a_run():
    record = execute(RunSpec(study="t", scenario="toy", controller="no_control", seed=0, periods=50,
                             max_seconds=1e-9))
    assert record["summary"]["steps_run"] == 1
    assert record["events"][0]["kind"] == "budget_stop"


def test_scale_skips_sizes_after_a_budget_hit():
    specs = [RunSpec(study="scale", scenario=f"swarm{n}", controller=c, seed=0, periods=10, max_seconds=5.0)
             for n in (8, 16) for c in ("jotp", "no_control")]
    first, second = scale.waves(specs)
    finished = [{"summary": {"controller": "jotp", "num_nodes": 8, "steps_run": 4, "periods": 10}},
                {"summary": {"controller": "no_control", "num_nodes": 8, "steps_run": 10, "periods": 10}}]
    keep, skipped = scale.prune(second, finished)
    assert [s.controller for s in keep] == ["no_control"]
    assert "8 drones hit the 5 s budget" in next(iter(skipped.values()))
    assert [s.scenario for s in first] == ["swarm8", "swarm8"]
