"""JOTP: joint congestion and power control with fixed routes and positions."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.jotp import JOTPPolicy
from decomposition.directive import Directive


def _env(periods: int = 30):
    return swarm_env.parallel_env("s3", physics="kinematic", max_periods=periods, message_size=34)


def test_jotp_never_changes_next_hops_or_position():
    env = _env()
    trace = controllers.run_episode(env, controllers.make_policies("jotp", env, scenario=env.scenario), seed=0)
    routes = trace.snapshots[0].routes
    start = trace.snapshots[0].positions_m
    for snap, actions in zip(trace.snapshots, trace.actions, strict=True):
        assert np.array_equal(snap.routes, routes)
        assert np.allclose(snap.positions_m, start)
        for agent, action in actions.items():
            assert action["motion_mode"] == 0
            assert env.action_space(agent).contains(
                {k: (np.asarray(v, dtype=env.action_space(agent)[k].dtype) if k != "motion_mode" else v)
                 for k, v in action.items()})
    powers = np.array([s.tx_power_w for s in trace.snapshots])
    assert not np.allclose(powers[-1], powers[0])  # it does control power
    rates = np.array([[a["set_rate"] for a in actions.values()] for actions in trace.actions])
    assert rates.any()  # and the sources' rates


def test_jotp_accepts_only_the_physical_and_transport_layers():
    with pytest.raises(ValueError, match="jotp"):
        JOTPPolicy(directive=Directive(objective="max_log_rate", layers=("physical", "transport", "network")))
    env = _env()
    env.reset(seed=0)
    policy = JOTPPolicy(scenario=env.scenario)
    policy.reset("S1", controllers.spec_for(env, "S1"))
    with pytest.raises(ValueError, match="jotp"):
        policy.set_directive(Directive(objective="max_log_rate", layers=("physical", "motion")))
