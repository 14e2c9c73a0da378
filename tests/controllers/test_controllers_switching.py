"""Objective switching on Scenario 1 (the paper's Fig. 8): min_power vs max_log_rate when session 1 stops."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

import controllers
import swarm_env
from decomposition import Directive

STOP_S, PERIODS = 45, 90
MIN_POWER = Directive(objective="min_power", layers=("physical", "transport"), constraints={"min_sinr_db": 12.0})
MAX_LOG_RATE = Directive(objective="max_log_rate", layers=("physical", "network", "transport"))


def _s1_with_session_one_stopping():
    base = swarm_env.scenarios.get("s1")
    sessions = list(base.sessions)
    sessions[0] = dataclasses.replace(sessions[0], stop_s=float(STOP_S))
    return dataclasses.replace(base, sessions=tuple(sessions))


def _run(directive: Directive, seed: int = 1):
    env = swarm_env.parallel_env(_s1_with_session_one_stopping(), physics="kinematic", max_periods=PERIODS,
                                 message_size=64, objective=directive.objective)
    policies = controllers.make_policies("swarmcontrol", env, directive=directive, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=seed)
    power_mw = np.array([s.tx_power_w for s in trace.snapshots]) * 1e3
    sending = np.array([[any(p is not None and i in p[:-1] for p in s.paths) for i in range(power_mw.shape[1])]
                        for s in trace.snapshots])
    path2 = trace.snapshots[STOP_S - 1].paths[1][:-1]
    rate2 = np.array([s.source_rate_bps[1] for s in trace.snapshots])
    before, after = slice(STOP_S - 10, STOP_S), slice(PERIODS - 10, PERIODS)
    return {"power": (power_mw * sending)[before].sum(1).mean(),
            "power2": (power_mw[before][:, path2].sum(1).mean(), power_mw[after][:, path2].sum(1).mean()),
            "rate2": (rate2[before].mean(), rate2[after].mean())}


@pytest.fixture(scope="module")
def runs():
    return {"min_power": _run(MIN_POWER), "max_log_rate": _run(MAX_LOG_RATE)}


def test_min_power_spends_less_power_than_max_log_rate(runs):
    assert runs["min_power"]["power"] < 0.8 * runs["max_log_rate"]["power"]


def test_under_min_power_session_two_raises_neither_power_nor_rate_when_session_one_stops(runs):
    before, after = runs["min_power"]["power2"]
    assert after <= before * 1.01
    before, after = runs["min_power"]["rate2"]
    assert after <= before * 1.01


def test_under_max_log_rate_session_two_takes_the_freed_capacity(runs):
    before, after = runs["max_log_rate"]["rate2"]
    assert after > 1.05 * before


def test_live_reprogramming_of_every_node_settles_the_power_within_three_periods():
    env = swarm_env.parallel_env("s1", physics="kinematic", max_periods=60, message_size=64)
    compile_s = []

    def to_min_power(step, env, policies):
        for policy in policies.values():
            start = time.perf_counter()
            policy.set_directive(MIN_POWER)
            compile_s.append(time.perf_counter() - start)
        env.set_objective("min_power")

    policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=1, events={30: to_min_power})
    assert all(report["ok"] for report in trace.status[31].values())
    assert all(policy.directive.objective == "min_power" for policy in policies.values())
    power = np.array([s.tx_power_w for s in trace.snapshots]).sum(1)
    final = power[-5:].mean()
    assert np.all(np.abs(power[33:] - final) <= 0.05 * final)  # settled 3 periods after the switch
    print(f"reprogramming: {max(compile_s) * 1e3:.0f} ms per node at most, {sum(compile_s) * 1e3:.0f} ms for all")
