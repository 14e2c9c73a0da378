"""Synchronous rounds: the medium closes a period on the nodes' end-of-period position samples, and a
node's decision waits (up to its peer deadline) for the last round's messages of its neighbors."""

from __future__ import annotations

import secrets

import numpy as np

from pps_bridge import wire
from pps_bridge.launch import NodeOptions, build_node
from pps_bridge.medium import MediumConfig, RadioMedium
from pps_bridge.peer import PeerCodec
from pps_bridge.radio import RadioMeasurement
from pps_bridge.swarm import free_base_port

ADDR = ("127.0.0.1", 9)


def _msg(**fields) -> bytes:
    return wire.encode(fields)


def test_medium_closes_a_period_on_tagged_position_samples():
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    try:
        start = medium.scenario.initial_positions_m()
        for i in range(medium.n):
            medium.flight.report(i, start[i], np.zeros(3))
        medium.start()
        hops = np.full(medium.world.num_sessions, medium.n).tolist()
        for i in range(medium.n):
            medium._handle(_msg(t="set", node=i, period=0, tx_power_dbm=[10.0], next_hop=hops,
                                set_rate=[0] * len(hops), source_rate_bps=[0.0] * len(hops), samples=i == 3), ADDR)
        assert medium.waiting()  # node 3 samples rounds: its period-0 position is still missing
        moved = start[3] + np.array([0.5, 0.0, 0.0])
        medium._handle(_msg(t="pos", node=3, p=moved.tolist(), v=[0, 0, 0], period=0), ADDR)
        medium._handle(_msg(t="pos", node=3, p=start[3].tolist(), v=[0, 0, 0]), ADDR)  # stream: ignored now
        medium._handle(_msg(t="pos", node=3, p=start[3].tolist(), v=[0, 0, 0], period=-1), ADDR)  # older: ignored
        assert not medium.waiting()
        record = medium.step()
        np.testing.assert_allclose(record["positions_m"][3], moved)
        assert record["late_nodes"] == []
    finally:
        medium.close()


def test_node_waits_for_the_last_rounds_peer_messages_until_its_deadline():
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    key = secrets.token_bytes(32)
    base = free_base_port(span=8)
    node, _ = build_node(NodeOptions(scenario="s5", agent=1, controller="best_response", connection="none",
                                     swarm_key=key, peer_base_port=base, num_peers=8, medium=medium.address,
                                     peer_deadline=0.5))
    try:
        for i in range(medium.n):
            medium.flight.report(i, medium.scenario.initial_positions_m()[i], np.zeros(3))
        medium.world.reset(0)
        view = medium.measurements()[1]

        def meas(period):
            return RadioMeasurement(period, float(period), view["L1_physical"], view["L3_network"],
                                    view["L4_transport"])

        m1 = meas(1)
        assert node.on_measurement(m1) is None  # round 1 waits for its in-range neighbors' round-0 messages
        expected = node.missing_peers()
        assert expected and 1 not in expected
        sender = min(expected)
        packet = PeerCodec(key, sender, 8).encode(0, np.zeros(node.spec.message_size, dtype=np.float32),
                                                  to=node.spec.index)
        node.peers.sock.sendto(packet, node.peers.bind_address)
        for _ in range(100):
            node.poll_peers()
            if sender not in node.missing_peers():
                break
        assert sender not in node.missing_peers()
        assert node._decide_if_ready(now=m1.received_s + 0.01) is None  # others still missing, deadline not yet
        assert node._decide_if_ready(now=m1.received_s + 1.0) is not None  # the deadline: decide without them
        assert node.stats.deadline_misses == 1 and node.decided_period == 1
        assert node.inbox.valid[sender] and node.inbox.sent_period[sender] == 0
        # a round-0 message arriving now is late: counted, kept for the next round, never raised
        late = min(expected - {sender})
        node.peers.sock.sendto(PeerCodec(key, late, 8).encode(0, np.ones(node.spec.message_size, np.float32),
                                                         to=node.spec.index),
                               node.peers.bind_address)
        for _ in range(100):
            node.poll_peers()
            if node.stats.late_messages:
                break
        assert node.stats.late_messages == 1
        # next round: only the neighbor heard last round is expected
        node._waiting = (meas(2), float("inf"), node._waiting[2] if node._waiting else
                         {int(j): True for j in view["L3_network"]["neighbor_id"]})
        assert node.missing_peers() == {sender}
    finally:
        node.close()
        medium.close()
