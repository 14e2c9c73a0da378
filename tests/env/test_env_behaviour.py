"""Environment behaviour: determinism, actions, snapshots, rewards, sessions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import swarm_env
from swarm_env.errors import ActionError, ScenarioError
from swarm_env.units import dbm_to_w


def _sampled_actions(env, step: int):
    return {a: env.action_space(a).sample() for a in env.agents}


def _run(physics: str, seed: int, steps: int, scenario: str = "s1"):
    env = swarm_env.parallel_env(scenario, physics=physics, max_periods=steps)
    env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(seed * 1000 + i)
    trace = []
    while env.agents:
        _obs, rewards, *_ = env.step(_sampled_actions(env, len(trace)))
        snap = env.snapshot()
        trace.append((snap.positions_m, snap.sinr, snap.queues_bits, snap.session_throughput_bps,
                      np.array([rewards[a] for a in env.possible_agents])))
    env.close()
    return trace


@pytest.mark.parametrize("physics", ["kinematic", "pybullet"])
def test_same_seed_same_200_step_trajectory_and_different_seeds_differ(physics):
    a = _run(physics, seed=7, steps=200)
    b = _run(physics, seed=7, steps=200)
    c = _run(physics, seed=8, steps=200)
    assert len(a) == len(b) == 200
    for step_a, step_b in zip(a, b, strict=True):
        for x, y in zip(step_a, step_b, strict=True):
            assert np.array_equal(x, y)
    assert any(not np.array_equal(x[1], y[1]) for x, y in zip(a, c, strict=True))


def _env(**options):
    env = swarm_env.parallel_env("toy", physics="kinematic", max_periods=50, **options)
    env.reset(seed=0)
    return env


def test_nan_wrong_shape_and_bad_discrete_actions_are_rejected_with_the_field():
    env = _env()
    base = {a: env.keep_action(a) for a in env.agents}
    bad = dict(base, A=dict(base["A"], tx_power_dbm=np.array([np.nan], dtype=np.float32)))
    with pytest.raises(ActionError, match=r"actions\['A'\]\.tx_power_dbm.*finite"):
        env.step(bad)
    bad = dict(base, B=dict(base["B"], velocity_mps=np.zeros(2)))
    with pytest.raises(ActionError, match=r"actions\['B'\]\.velocity_mps.*shape \(3,\)"):
        env.step(bad)
    bad = dict(base, C=dict(base["C"], next_hop=np.array([9, 0])))
    with pytest.raises(ActionError, match=r"actions\['C'\]\.next_hop.*integers in"):
        env.step(bad)
    bad = dict(base, C=dict(base["C"], motion_mode=5))
    with pytest.raises(ActionError, match=r"actions\['C'\]\.motion_mode.*\[0, 2\]"):
        env.step(bad)
    missing = {a: v for a, v in base.items() if a != "E"}
    with pytest.raises(ActionError, match=r"actions\['E'\]"):
        env.step(missing)
    extra = dict(base, A=dict(base["A"], thrust=1.0))
    with pytest.raises(ActionError, match=r"actions\['A'\]\.thrust.*one of the keys"):
        env.step(extra)


def test_out_of_bounds_boxes_are_clipped_by_default_and_rejected_on_request():
    env = _env()
    actions = {a: env.keep_action(a) for a in env.agents}
    actions["A"]["tx_power_dbm"] = np.array([40.0], dtype=np.float32)
    env.step(actions)
    assert env.snapshot().tx_power_w[0] == pytest.approx(dbm_to_w(10.0))  # clipped to p_max
    strict = _env(action_out_of_bounds="raise")
    actions = {a: strict.keep_action(a) for a in strict.agents}
    actions["A"]["tx_power_dbm"] = np.array([40.0], dtype=np.float32)
    with pytest.raises(ActionError, match="tx_power_dbm"):
        strict.step(actions)


def test_unknown_option_and_bad_option_values_name_the_option():
    with pytest.raises(ScenarioError, match="colour: unknown environment option"):
        swarm_env.parallel_env("toy", colour="red")
    with pytest.raises(ScenarioError, match=r"objective.*max_log_rate"):
        swarm_env.parallel_env("toy", objective="max_fun")
    with pytest.raises(ScenarioError, match=r"physics.*pybullet"):
        swarm_env.parallel_env("toy", physics="unity")
    with pytest.raises(ScenarioError, match=r"scenario.*s1"):
        swarm_env.parallel_env("nowhere")


def test_snapshot_has_the_documented_fields_and_is_read_only():
    env = _env()
    env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    n, s = 5, 2
    assert snap.node_ids == ("A", "B", "C", "D", "E")
    assert snap.positions_m.shape == (n, 3) and snap.velocities_mps.shape == (n, 3)
    assert snap.tx_power_w.shape == (n,) and snap.gain.shape == (n, n) and snap.sinr.shape == (n, n)
    assert snap.goodput_bps.shape == (n, n) and snap.routes.shape == (s, n) and snap.queues_bits.shape == (s, n)
    assert snap.session_throughput_bps.shape == (s,) and snap.noise_w > 0
    assert np.all(np.diag(snap.gain) == 0)
    with pytest.raises(ValueError):
        snap.positions_m[0, 0] = 1.0


def test_min_hop_routes_carry_traffic_through_a_relay_on_the_toy():
    env = _env()
    for _ in range(10):
        env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    for path in snap.paths:
        assert path is not None and len(path) == 3 and path[1] in (2, 3)  # through C or D
    assert np.all(snap.session_throughput_bps > 0)


@pytest.mark.parametrize("split", ["shared", "local"])
@pytest.mark.parametrize("objective", ["max_log_rate", "min_power", "max_sum_rate"])
def test_per_agent_rewards_sum_to_the_objective(objective, split):
    env = _env(objective=objective, reward_split=split)
    for _ in range(3):
        _, rewards, *_ = env.step({a: env.keep_action(a) for a in env.agents})
    assert sum(rewards.values()) == pytest.approx(env.snapshot().objective_value)


def test_max_log_rate_reward_is_the_log_of_delivered_rates():
    env = _env(objective="max_log_rate")
    for _ in range(5):
        _, rewards, *_ = env.step({a: env.keep_action(a) for a in env.agents})
    thr = env.snapshot().session_throughput_bps
    assert sum(rewards.values()) == pytest.approx(float(np.sum(np.log(np.maximum(thr, 1.0) / 1e3))))


def test_a_session_stops_at_its_stop_time():
    base = swarm_env.scenarios.get("toy")
    sessions = (replace(base.sessions[0], stop_s=5.0), base.sessions[1])
    env = swarm_env.parallel_env(base.with_changes(sessions=sessions), physics="kinematic", max_periods=20)
    env.reset(seed=0)
    for _ in range(20):
        env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    assert not snap.session_active[0] and snap.session_active[1]
    assert snap.session_throughput_bps[0] == 0.0 and snap.queues_bits[0].sum() == 0.0


def test_truncation_after_max_periods():
    env = _env()
    env.reset(seed=1)
    for step in range(50):
        _, _, terms, truncs, _ = env.step({a: env.keep_action(a) for a in env.agents})
        assert not any(terms.values())
        assert all(truncs.values()) == (step == 49)
    assert env.agents == []


def test_neighbor_positions_are_known_only_within_radio_range():
    env = swarm_env.parallel_env("s3", physics="kinematic", max_periods=5)
    obs, _ = env.reset(seed=0)
    truth = env.snapshot().positions_m
    seen_in, seen_out = 0, 0
    for o in obs.values():
        net = o["L3_network"]
        for slot, j in enumerate(net["neighbor_id"]):
            if net["neighbor_in_range"][slot]:
                assert np.allclose(net["neighbor_position_m"][slot], truth[j], atol=1e-5)
                seen_in += 1
            else:
                assert np.all(net["neighbor_position_m"][slot] == 0) and net["neighbor_distance_m"][slot] == 0
                seen_out += 1
    assert seen_in > 0 and seen_out > 0  # s3 has both near and far pairs


def test_a_failed_relay_goes_silent_and_its_agent_terminates():
    env = _env()
    for _ in range(5):
        env.step({a: env.keep_action(a) for a in env.agents})
    assert env.snapshot().paths[0] == (0, 2, 4)  # A -> C -> E
    env.fail_node("C")
    actions = {a: env.keep_action(a) for a in env.agents if a != "C"}
    _, _, terms, _, infos = env.step(actions)
    assert terms["C"] and infos["C"] == {"failed": True} and not terms["A"]
    assert "C" not in env.agents
    snap = env.snapshot()
    assert snap.tx_power_w[2] == 0.0 and snap.paths[0] is None and snap.queues_bits[:, 2].sum() == 0.0
    assert np.all(snap.goodput_bps[2] == 0.0) and np.all(snap.goodput_bps[:, 2] == 0.0)
    # re-routing A through D restores session A-E
    for _ in range(8):
        actions = {a: env.keep_action(a) for a in env.agents}
        actions["A"]["next_hop"] = np.array([3, 5])
        env.step(actions)
    snap = env.snapshot()
    assert snap.paths[0] == (0, 3, 4) and snap.goodput_bps[0, 3] > 0 and snap.forwarded_bps[0, 3] > 0


def test_objective_switch_changes_the_reward_from_the_next_step():
    env = _env(objective="max_log_rate")
    env.step({a: env.keep_action(a) for a in env.agents})
    env.set_objective("min_power")
    _, rewards, *_ = env.step({a: env.keep_action(a) for a in env.agents})
    snap = env.snapshot()
    assert snap.objective == "min_power"
    assert sum(rewards.values()) == pytest.approx(snap.objective_value)
    with pytest.raises(ScenarioError, match="objective"):
        env.set_objective("max_joy")
