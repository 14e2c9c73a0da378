"""The radio medium is the environment's radio + data plane on reported positions; a node's
observation has the environment's exact form."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
import swarm_env
from pps_bridge.decision import DecisionPlane
from pps_bridge.medium import RADIO_KEYS, MediumConfig, RadioMedium
from pps_bridge.observation import PeerInbox, build_observation
from pps_bridge.peer import PeerMessage
from pps_bridge.register import RegisterPlane
from pps_bridge.setup import env_options


def _settings(action):
    return {"t": "set", "period": 0, "tx_power_dbm": np.asarray(action["tx_power_dbm"]).tolist(),
            "next_hop": np.asarray(action["next_hop"]).tolist(), "set_rate": np.asarray(action["set_rate"]).tolist(),
            "source_rate_bps": np.asarray(action["source_rate_bps"]).tolist()}


def test_medium_reproduces_the_environment_on_the_same_positions_and_settings():
    """Drive the env with best_response; feed the medium the env's positions and the same settings:
    every node's L1/L3/L4 measurement and the throughput must equal the env's, period by period."""
    env = swarm_env.parallel_env("s5", **env_options())
    medium = RadioMedium(MediumConfig("s5", seed=3, env_options={"message_size": 64}))
    try:
        obs, _ = env.reset(seed=3)
        policies = controllers.make_policies("best_response", env)
        for a in env.possible_agents:
            policies[a].reset(a, controllers.spec_for(env, a))
        snap = env.snapshot()
        for i in range(medium.n):
            medium.flight.report(i, snap.positions_m[i], snap.velocities_mps[i])
        medium.start()
        for _ in range(12):
            for i, view in enumerate(medium.measurements()):
                agent = env.possible_agents[i]
                for key in RADIO_KEYS:
                    for field, value in view[key].items():
                        np.testing.assert_allclose(value, obs[agent][key][field], rtol=1e-6, atol=1e-3,
                                                   err_msg=f"{agent}.{key}.{field}")
            actions = {a: policies[a].act(obs[a]) for a in env.agents}
            for i, a in enumerate(env.possible_agents):
                medium.settings[i] = _settings(actions[a])
                medium.settings_period[i] = medium.period
            obs, *_ = env.step(actions)
            snap = env.snapshot()
            for i in range(medium.n):
                medium.flight.report(i, snap.positions_m[i], snap.velocities_mps[i])
            record = medium.step()
            assert record["network_throughput_bps"] == pytest.approx(float(np.sum(snap.session_throughput_bps)),
                                                                     rel=1e-9)
        assert record["network_throughput_bps"] > 0
    finally:
        env.close()
        medium.close()


def test_medium_ignores_bad_settings_and_datagrams():
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    try:
        for i in range(medium.n):
            medium.flight.report(i, medium.scenario.initial_positions_m()[i], np.zeros(3))
        medium.start()
        medium._handle(b"not json", ("127.0.0.1", 9))
        medium._handle(b'{"t": "set", "node": 99}', ("127.0.0.1", 9))
        medium.settings[2] = {"t": "set", "period": 0, "tx_power_dbm": ["x"], "next_hop": [1], "set_rate": [],
                              "source_rate_bps": None}
        medium.step()
        assert medium.bad_datagrams == 3 and 2 not in medium.settings
    finally:
        medium.close()


def test_node_observation_has_the_environment_form():
    env = swarm_env.parallel_env("s5", **env_options())
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    try:
        env.reset(seed=0)
        agent = "R1"
        spec = controllers.spec_for(env, agent)
        for i in range(medium.n):
            medium.flight.report(i, medium.scenario.initial_positions_m()[i], np.zeros(3))
        medium.start()
        view = medium.measurements()[spec.index]
        reg = RegisterPlane()
        reg["LUT_L0"].write_many({"position_m": [6.5, 6.5, 2.0], "velocity_mps": [0.1, 0, 0],
                                  "battery_fraction": 0.9}, "mavlink")
        for key, table in (("L1_physical", "LUT_L1"), ("L3_network", "LUT_L3"), ("L4_transport", "LUT_L4")):
            reg[table].write_many(view[key], "radio")
        inbox = PeerInbox(spec.num_nodes, spec.message_size)
        sender = int(view["L3_network"]["neighbor_id"][0])
        inbox.offer(PeerMessage(sender, 1, 0.0, 0, np.ones(spec.message_size, np.float32), 0.0))
        inbox.offer(PeerMessage(5, 1, 0.0, 1, np.ones(spec.message_size, np.float32), 0.0))  # sent "now": waits
        inbox.offer(PeerMessage(4, 1, 0.0, 0, np.ones(3, np.float32), 0.0))  # wrong size: dropped
        inbox.deliver(1, {sender: True, 5: True})
        obs = build_observation(spec.observation_space, reg, inbox, 1, spec.hold)
        assert spec.observation_space.contains(obs)
        assert obs["messages"]["valid"][0] == 1 and obs["messages"]["age_steps"][0] == 1
        assert obs["messages"]["valid"].sum() == 1 and inbox.wrong_size == 1 and len(inbox.pending) == 1
        # the decision plane writes the solution tables from a real policy's action
        policy = controllers.make_policies("best_response", env)[agent]
        policy.reset(agent, spec)
        action = DecisionPlane(policy, spec, reg).decide(obs, 1)
        assert spec.action_space.contains(action)
        np.testing.assert_array_equal(reg["LUT_S3"].get("next_hop"), action["next_hop"])
        assert reg["LUT_S0"].get("period") == 1
    finally:
        env.close()
        medium.close()
