"""Frames and units, the register plane, and authenticated peer messaging."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest

from pps_bridge.calibration import B205MINI_2_4GHZ, TxGainCalibration
from pps_bridge.errors import BridgeError
from pps_bridge.frames import VehicleFrame, enu_to_ned, ned_to_enu
from pps_bridge.peer import PeerCodec, PeerEndpoint
from pps_bridge.register import RegisterPlane, StaleEntryError, WriterConflictError
from pps_bridge.safety import SetpointGuard, keep_separation

KEY = b"k" * 32


def test_enu_ned_both_ways():
    east_north_up = np.array([1.0, 2.0, 3.0])  # 1 m east, 2 m north, 3 m up
    assert enu_to_ned(east_north_up).tolist() == [2.0, 1.0, -3.0]
    assert ned_to_enu([2.0, 1.0, -3.0]).tolist() == [1.0, 2.0, 3.0]
    rng = np.random.default_rng(0)
    many = rng.normal(size=(10, 3))
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(many)), many)
    with pytest.raises(BridgeError, match="vector_enu"):
        enu_to_ned([1.0, 2.0])


def test_vehicle_frame_home_offsets():
    frame = VehicleFrame.for_home([10.0, 5.0, 0.0], origin_m=[1.0, 1.0, 0.0])
    # 2 m north, 3 m east, 4 m up of home (NED z = -4)
    world = frame.local_ned_to_world([2.0, 3.0, -4.0])
    np.testing.assert_allclose(world, [13.0, 7.0, 4.0])
    np.testing.assert_allclose(frame.world_to_local_ned(world), [2.0, 3.0, -4.0])
    np.testing.assert_allclose(frame.velocity_ned_to_world([1.0, 0.0, -0.5]), [0.0, 1.0, 0.5])
    with pytest.raises(BridgeError, match="home_world_m"):
        VehicleFrame.for_home([np.nan, 0, 0])


def test_tx_gain_calibration():
    cal = B205MINI_2_4GHZ
    for p in (-50.0, -12.3, 0.0, 5.0):
        assert cal.power_dbm_for_gain(cal.gain_for_power_dbm(p)) == pytest.approx(p)
    assert cal.gain_for_power_dbm(0.0) == pytest.approx(70.0)
    assert cal.gain_for_power_dbm(99.0) == pytest.approx(89.75)  # clipped at the radio's maximum
    with pytest.raises(BridgeError, match="strictly increasing"):
        TxGainCalibration((0.0, 10.0), (5.0, 1.0))
    custom = TxGainCalibration.from_points([(10, -20), (0, -30)])
    assert custom.gain_for_power_dbm(-25) == pytest.approx(5.0)


def test_register_one_writer_staleness_and_readonly():
    now = [0.0]
    reg = RegisterPlane(clock=lambda: now[0])
    l0 = reg["LUT_L0"]
    l0.write("position_m", np.array([1.0, 2.0, 3.0]), writer="mavlink")
    with pytest.raises(WriterConflictError, match="owned by 'mavlink'"):
        l0.write("position_m", [0, 0, 0], writer="other")
    value = l0.get("position_m")
    with pytest.raises(ValueError):
        value[0] = 9.0  # readers get read-only values
    now[0] = 0.5
    assert l0.get("position_m", max_age_s=1.0)[2] == 3.0
    now[0] = 2.0
    with pytest.raises(StaleEntryError, match="old"):
        l0.get("position_m", max_age_s=1.0)
    assert l0.get("position_m", max_age_s=1.0, default=None) is None
    with pytest.raises(StaleEntryError, match="never written"):
        reg["LUT_S3"].get("next_hop")
    with pytest.raises(BridgeError, match="table"):
        reg["LUT_L2"]


def test_register_concurrent_readers_see_whole_values():
    reg = RegisterPlane()
    table = reg["LUT_L1"]
    stop = threading.Event()
    bad = []

    def writer():
        k = 0
        while not stop.is_set():
            table.write("gain_db", np.full(64, float(k)), writer="radio")
            k += 1

    def reader():
        while not stop.is_set():
            v = table.get("gain_db", default=None)
            if v is not None and not (v == v[0]).all():
                bad.append(v)

    threads = [threading.Thread(target=writer)] + [threading.Thread(target=reader) for _ in range(3)]
    for t in threads:
        t.start()
    threading.Event().wait(0.3)
    stop.set()
    for t in threads:
        t.join()
    assert not bad


def _pair(loss=0.0):
    socks = []
    ports = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        ports.append(s.getsockname()[1])
        socks.append(s)
    for s in socks:
        s.close()
    addrs = [("127.0.0.1", p) for p in ports]
    a = PeerEndpoint(PeerCodec(KEY, 0, 2), addrs[0], addrs, loss_prob=loss, seed=1)
    b = PeerEndpoint(PeerCodec(KEY, 1, 2), addrs[1], addrs)
    return a, b


def _drain(endpoint, want, tries=200):
    got = []
    for _ in range(tries):
        got += endpoint.poll()
        if len(got) >= want:
            break
        threading.Event().wait(0.002)
    return got


def test_peer_roundtrip_and_discovery():
    a, b = _pair()
    try:
        a.send(7, np.arange(5, dtype=np.float32))
        got = _drain(b, 1)
        assert len(got) == 1 and got[0].sender == 0 and got[0].period == 7
        np.testing.assert_array_equal(got[0].values, np.arange(5))
        assert b.alive_neighbors(within_s=5.0) == (0,)
    finally:
        a.close()
        b.close()


def test_forged_replayed_stale_malformed_unknown_are_dropped_and_counted():
    clock = [1000.0]
    rx = PeerCodec(KEY, 1, 3, max_skew_s=1.0, clock=lambda: clock[0])
    tx = PeerCodec(KEY, 0, 3, clock=lambda: clock[0])
    good = tx.encode(1, np.ones(3), to=1)
    assert rx.decode(good) is not None
    assert rx.decode(good) is None and rx.counters.replayed == 1  # replay
    forged_payload = bytearray(tx.encode(2, np.ones(3), to=1))
    forged_payload[50] ^= 0xFF
    assert rx.decode(bytes(forged_payload)) is None and rx.counters.forged == 1
    wrong_key = PeerCodec(b"x" * 32, 0, 3, clock=lambda: clock[0]).encode(3, np.ones(3), to=1)
    assert rx.decode(wrong_key) is None and rx.counters.forged == 2
    old = tx.encode(4, np.ones(3), to=1)
    clock[0] += 5.0
    assert rx.decode(old) is None and rx.counters.stale == 1
    assert rx.decode(b"garbage") is None and rx.decode(b"\x00" * 80) is None and rx.counters.malformed == 2
    outsider = PeerCodec(KEY, 2, 3, clock=lambda: clock[0])
    outsider.node_index = 9  # claims an index outside the swarm
    assert rx.decode(outsider.encode(1, np.ones(1), to=1)) is None and rx.counters.unknown == 1
    # out-of-order inside the window is accepted once
    p1, p2 = tx.encode(5, np.ones(1), to=1), tx.encode(6, np.ones(1), to=1)
    assert rx.decode(p2) is not None and rx.decode(p1) is not None and rx.decode(p1) is None
    assert rx.counters.accepted == 3


def test_loss_injection_is_seeded_and_about_right():
    a, b = _pair(loss=0.3)
    try:
        received = 0
        for burst in range(8):
            for k in range(50):
                a.send(50 * burst + k, np.zeros(1))
            received += len(_drain(b, a.codec.counters.sent - received))
        lost = a.codec.counters.lost_injected
        assert 90 <= lost <= 150  # 30 % of 400 is 120
        assert received == 400 - lost
    finally:
        a.close()
        b.close()


def test_bad_swarm_key_is_rejected():
    with pytest.raises(BridgeError, match="swarm_key"):
        PeerCodec(b"short", 0, 2)


def test_setpoint_guard_and_separation():
    guard = SetpointGuard(np.zeros(3), np.array([10.0, 10.0, 5.0]), max_speed_mps=1.0)
    np.testing.assert_array_equal(guard.position([12.0, -1.0, 3.0]), [10.0, 0.0, 3.0])
    assert np.linalg.norm(guard.velocity([3.0, 4.0, 0.0])) == pytest.approx(1.0)
    # at the fence, a velocity pushing out is zeroed, one pushing in is kept
    np.testing.assert_allclose(guard.velocity([0.5, -0.5, 0.0], position_m=[10.0, 5.0, 2.0]), [0.0, -0.5, 0.0])
    with pytest.raises(BridgeError, match="position setpoint"):
        guard.position([np.nan, 0, 0])
    target = keep_separation([5.0, 5.0, 2.0], [[5.5, 5.0, 2.0], [0.0, 0.0, 0.0]], 1.0)
    assert np.linalg.norm(target - [5.5, 5.0, 2.0]) >= 1.0 - 1e-9
    np.testing.assert_allclose(target, [4.4995, 5.0, 2.0], atol=1e-3)
    np.testing.assert_array_equal(keep_separation([1.0, 1.0, 1.0], np.zeros((0, 3)), 1.0), [1.0, 1.0, 1.0])
