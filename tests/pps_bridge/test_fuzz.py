"""Fuzz: random bytes and random valid-but-wrong MAVLink messages at the node's parsers and
handlers (motion driver, emulator, peers, radio medium datagrams) never raise."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge import wire
from pps_bridge.emulator import EmulatorConfig, VehicleEmulator
from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import MavlinkUdpLink
from pps_bridge.medium import MediumConfig, RadioMedium
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.peer import PeerCodec
from pps_bridge.safety import SetpointGuard

M = mavlink2
CLASSES = sorted(M.mavlink_map.values(), key=lambda c: c.msgname)
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
              "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-(2**63), 2**63 - 1)}
FLOATS = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1.0, -1.0]))


def _value(ftype: str, length: int):
    if ftype == "char":
        return st.binary(max_size=max(length, 1)).map(lambda b: b.replace(b"\x00", b"a"))
    base = FLOATS if ftype in ("float", "double") else st.integers(*INT_RANGES[ftype])
    return st.lists(base, min_size=length, max_size=length) if length else base


@st.composite
def mavlink_messages(draw):
    cls = draw(st.sampled_from(CLASSES))
    values = [draw(_value(t, n)) for t, n in zip(cls.fieldtypes, cls.array_lengths, strict=True)]
    msg = cls(*values)
    sender = M.MAVLink(None, srcSystem=draw(st.sampled_from([1, 1, 2, 255])),
                       srcComponent=draw(st.sampled_from([1, 1, 190])))
    try:
        return msg.pack(sender)
    except Exception:  # a value pymavlink itself cannot pack: not a valid message, try bytes instead
        return draw(st.binary(max_size=64))


def _driver():
    link = MavlinkUdpLink(("127.0.0.1", 0), None, source_system=1, source_component=191)
    guard = SetpointGuard(np.array([-10.0, -10.0, 0.0]), np.array([10.0, 10.0, 10.0]), 1.0)
    return MavlinkMotionDriver(link, VehicleFrame(), guard)


DRIVER = _driver()
EMULATOR = VehicleEmulator(EmulatorConfig(index=0, personality="px4"),
                           MavlinkUdpLink(("127.0.0.1", 0), ("127.0.0.1", 9), source_system=1, source_component=1))
EMULATOR_AP = VehicleEmulator(EmulatorConfig(index=0, personality="ardupilot"),
                              MavlinkUdpLink(("127.0.0.1", 0), ("127.0.0.1", 9), source_system=1, source_component=1))
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _feed(packet: bytes) -> None:
    for parser in (DRIVER.link.mav, EMULATOR.link.mav):
        try:
            msgs = parser.parse_buffer(packet) or []
        except Exception:
            msgs = []  # the link counts and drops what pymavlink cannot parse (`MavlinkUdpLink.recv`)
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                continue
            DRIVER._handle(m)
            EMULATOR.handle(m)
            EMULATOR_AP.handle(m)


@FUZZ
@given(st.lists(mavlink_messages(), min_size=1, max_size=4))
def test_random_valid_mavlink_messages_never_crash(packets):
    for p in packets:
        _feed(p)
    EMULATOR.tick(0.01)
    EMULATOR_AP.tick(0.01)
    # the driver still takes a good telemetry message afterwards
    good = M.MAVLink_local_position_ned_message(0, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0).pack(
        M.MAVLink(None, srcSystem=1, srcComponent=1))
    _feed(good)
    np.testing.assert_allclose(DRIVER.telemetry.position_m, [2.0, 1.0, 3.0])
    assert np.isfinite(EMULATOR.position_m).all() and np.isfinite(EMULATOR_AP.position_m).all()


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_never_crash(data):
    _feed(data)
    codec = PeerCodec(b"k" * 32, 1, 8)
    assert codec.decode(data) is None
    assert wire.decode(data) is None or isinstance(wire.decode(data), dict)


def test_random_bytes_over_real_sockets_are_counted():
    rng = np.random.default_rng(0)
    link = MavlinkUdpLink(("127.0.0.1", 0), None, source_system=1, source_component=191)
    sender = MavlinkUdpLink(("127.0.0.1", 0), link.local_address, source_system=9, source_component=1)
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    try:
        for _ in range(200):
            junk = rng.bytes(int(rng.integers(1, 200)))
            sender.write(junk)
            medium._handle(junk, ("127.0.0.1", 9))
        sender.write(b"\xfd" * 50)
        got = link.recv(0.5)
        assert all(m.get_type() != "BAD_DATA" for m in got)
        assert medium.bad_datagrams == 200
        for bad in (b'{"t":"pos","node":1,"p":[1,2],"v":"x"}', b'{"t":"set","node":0,"period":"a"}'):
            medium._handle(bad, ("127.0.0.1", 9))  # wrong shapes/types are ignored
        assert not medium.reported[1] and 0 not in medium.settings
    finally:
        link.close()
        sender.close()
        medium.close()
