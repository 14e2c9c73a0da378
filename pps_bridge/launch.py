"""Building and starting one node from its options (what ``swarmcontrol-node`` does, reusable in tests)."""

from __future__ import annotations

import errno
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.decision import DecisionPlane
from pps_bridge.errors import bridge_error
from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import parse_connection
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.node import DEFAULT_PEER_DEADLINE, PpsNode
from pps_bridge.oplog import log_event
from pps_bridge.peer import PeerCodec, PeerEndpoint, PeerKeys
from pps_bridge.radio import SimulatedRadio
from pps_bridge.register import RegisterPlane
from pps_bridge.safety import LatencyCompensation, SeparationFilter, SetpointGuard, Watchdog
from pps_bridge.setup import configure_node, env_options

START_TOLERANCE_M = 0.01  # the mission starts with the vehicle this close to its scenario start position
START_SPEED_MPS = 0.02  # ... and this slow
LOCKSTEP_START_TOLERANCE_M = 2e-6  # in lockstep the bridge flies the simulation's own trajectory: start there
LOCKSTEP_START_SPEED_MPS = 1e-5
log = logging.getLogger("pps_bridge.launch")


@dataclass
class NodeOptions:
    """Everything one node is configured with (the CLI flags of ``swarmcontrol-node``)."""

    scenario: str = "s5"
    agent: str | int = 0
    controller: str = "swarmcontrol"
    policy_options: dict[str, Any] = field(default_factory=dict)
    connection: str = "udpin:127.0.0.1:14540"
    # udpin: the autopilot's address, the only one the link talks to; None: the first HEARTBEAT of
    # system index + 1, component 1 pins it (`pps_bridge.mavlink_link`, "Pinning")
    autopilot_address: tuple[str, int] | None = None
    # MAVLink 2 signing key (32 bytes): every frame signed, unsigned or badly signed ones dropped
    signing_key: bytes | None = None
    swarm_key: bytes = b""
    # this drone's own peer keys (`pps_bridge.peer.PeerKeys`, a key file per drone): with them it cannot
    # pose as another drone; None: every key derived from ``swarm_key`` (any holder can pose as any drone)
    peer_keys: PeerKeys | None = None
    peer_base_port: int = 14640
    peer_host: str = "127.0.0.1"
    # where every node listens for peer messages, index j → (host, port); None: peer_host:peer_base_port + j
    peer_addresses: list[tuple[str, int]] | None = None
    num_peers: int | None = None
    peer_loss: float = 0.0
    # the decision waits up to this fraction of the control period for the last round's messages of the
    # neighbors heard then (a late message is used in the next round)
    peer_deadline: float = DEFAULT_PEER_DEADLINE
    medium: tuple[str, int] = ("127.0.0.1", 14740)
    message_size: int = 64
    seed: int = 0
    stream_hz: float = 10.0
    on_exit: str = "land"
    heartbeat_timeout_s: float = 3.0
    telemetry_timeout_s: float = 1.0  # LOCAL_POSITION_NED older than this (heartbeats arriving): hold
    peer_timeout_s: float = 5.0
    solution_timeout_s: float = 5.0
    land_after_s: float = 10.0
    require_peers: bool = True
    fence_margin_m: float = 0.5
    # the on-board separation filter (the simulation's barrier on the commanded motion, with the neighbors'
    # beacons); on where the scenario has a min separation > 0
    separation_filter: bool = True
    # targets moved to make up for the decision's latency, so a period's flight ends where the
    # simulation's does (`LatencyCompensation`)
    latency_compensation: bool = True
    telemetry_hz: float = 50.0  # LOCAL_POSITION_NED rate asked of the autopilot (fresher positions)
    time_scale: float = 1.0  # vehicle seconds per wall second (the emulators' --speed; 1 on real drones)
    # fly each period step by step against lockstep emulators (``swarmcontrol-emulate --lockstep``):
    # the simulation's trajectory, for comparisons (no latency compensation: there is no latency)
    lockstep: bool = False
    origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the swarm's origin in the scenario frame
    home_offset_m: tuple[float, float, float] | None = None  # home - origin; None: the start position's
    # ground point, (x, y, 0), where the emulated vehicles start


def build_node(o: NodeOptions) -> tuple[PpsNode, np.ndarray]:
    """The node and the scenario position it must fly to before the mission starts."""
    if not (isinstance(o.time_scale, (int, float)) and 0 < o.time_scale < float("inf")):
        raise bridge_error("time_scale", o.time_scale, "a finite number > 0 (vehicle seconds per wall second)")
    if not isinstance(o.separation_filter, bool):
        raise bridge_error("separation_filter", o.separation_filter, (True, False))
    if not isinstance(o.latency_compensation, bool):
        raise bridge_error("latency_compensation", o.latency_compensation, (True, False))
    if not isinstance(o.lockstep, bool):
        raise bridge_error("lockstep", o.lockstep, (True, False))
    spec, policy, scenario = configure_node(o.scenario, o.agent, o.controller, env_options(o.message_size),
                                            **o.policy_options)
    index = spec.index
    n = o.num_peers or spec.num_nodes
    if n != spec.num_nodes:
        raise bridge_error("peers", f"{n} nodes", f"{spec.num_nodes}, one per node of scenario {o.scenario!r}")
    register = RegisterPlane()
    start_m = np.asarray(scenario.initial_positions_m()[index], dtype=float)
    lo = np.asarray(scenario.bounds.min_m, dtype=float) + o.fence_margin_m
    hi = np.asarray(scenario.bounds.max_m, dtype=float) - o.fence_margin_m
    lo[2] = max(lo[2], 0.3)
    guard = SetpointGuard(lo, hi, scenario.flight.max_speed_mps)
    driver = None
    if o.connection != "none":
        link = _bound("connection", o.connection, lambda: parse_connection(
            o.connection, o.autopilot_address, source_system=index + 1, source_component=191, pin=True,
            expect_system=index + 1, expect_component=mavlink2.MAV_COMP_ID_AUTOPILOT1, signing_key=o.signing_key,
            require_signing=o.signing_key is not None))
        origin = np.asarray(o.origin_m, dtype=float)
        offset = (np.array([start_m[0], start_m[1], 0.0]) - origin if o.home_offset_m is None
                  else np.asarray(o.home_offset_m, dtype=float))
        frame = VehicleFrame(origin, offset)
        driver = MavlinkMotionDriver(link, frame, guard, register=register, stream_hz=o.stream_hz,
                                     target_system=index + 1).start()
    if o.peer_addresses is not None:
        addresses = [(str(h), int(p)) for h, p in o.peer_addresses]
        if len(addresses) != n:
            raise bridge_error("peer_addresses", f"{len(addresses)} addresses", f"{n}, one per node")
        bind = ("0.0.0.0", addresses[index][1])
    else:
        addresses = [(o.peer_host, o.peer_base_port + j) for j in range(n)]
        bind = addresses[index]
    peers = _bound("peers", f"{bind[0]}:{bind[1]}", lambda: PeerEndpoint(
        PeerCodec(o.peer_keys or o.swarm_key, index, n), bind, addresses, loss_prob=o.peer_loss,
        seed=o.seed * 1000 + index))
    radio = SimulatedRadio(index, o.medium, spec.p_min_dbm, spec.p_max_dbm)
    watchdog = Watchdog(o.heartbeat_timeout_s, o.peer_timeout_s, o.solution_timeout_s, o.land_after_s,
                        require_peers=o.require_peers and n > 1, telemetry_timeout_s=o.telemetry_timeout_s)
    separation = None
    if o.separation_filter and driver is not None and scenario.flight.min_separation_m > 0:
        separation = SeparationFilter.for_scenario(scenario, index)
    compensation = None
    hz = physics_hz(o.message_size)  # the simulation's flight model step
    if o.latency_compensation and driver is not None and not o.lockstep:
        fl = scenario.flight
        compensation = LatencyCompensation(fl.max_speed_mps, fl.max_accel_mps2, spec.control_period_s, hz)
    node = PpsNode(DecisionPlane(policy, spec, register), register, radio, peers, driver,
                   fixed_position_m=start_m if driver is None else None, watchdog=watchdog, on_exit=o.on_exit,
                   position_report_hz=o.telemetry_hz, peer_deadline=o.peer_deadline, separation=separation,
                   compensation=compensation, lockstep=o.lockstep, lockstep_physics_hz=hz)
    node.telemetry_hz = o.telemetry_hz
    node.time_scale = float(o.time_scale)
    return node, start_m


def _bound(name: str, where: str, make: Any) -> Any:
    """``make()``, with a UDP port that cannot be bound named as the flag that chose it."""
    try:
        return make()
    except OSError as err:
        why = "in use (another process listens there)" if err.errno == errno.EADDRINUSE else err.strerror
        raise bridge_error(name, where, f"a free local UDP port (this one: {why})") from None
    except OverflowError:
        raise bridge_error(name, where, "ports in [1, 65535]") from None


def physics_hz(message_size: int) -> float:
    """The physics step rate of the simulation the nodes share (the lockstep step)."""
    from swarm_env.environment.config import EnvConfig

    return float(EnvConfig.from_options(**env_options(message_size)).resolved_physics_hz)


def fly_to_start(node: PpsNode, start_m: np.ndarray, stop: threading.Event | None = None,
                 timeout_s: float = 30.0) -> float:
    """Connect, take off and fly to the scenario's start position; returns the seconds it took.
    A vehicle already flying (armed and in the air: a companion restarted in flight) is taken over
    where it is, without a takeoff. In lockstep the vehicle then hands its clock to the node (a step
    of 0 s), so nothing moves until the first period is flown."""
    t0 = time.monotonic()
    driver = node.driver
    if driver is None:
        return 0.0
    driver.connect(timeout_s)
    rate = getattr(node, "telemetry_hz", 0.0)
    if rate > 0:
        driver.request_message_interval(mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate)
    if _flying(driver, stop):
        log_event(log, logging.WARNING, "takeover_in_flight", mode=driver.mode,
                  position_m=np.round(driver.telemetry.position_m, 3).tolist() if driver.telemetry else None)
        driver.set_position_target(driver.telemetry.position_m)  # hold where it is, then take control
        driver.start_external_control()
        node.takeover = True
        return time.monotonic() - t0
    driver.takeoff(float(start_m[2]), stop=None if stop is None else stop.is_set)
    driver.set_position_target(start_m)
    deadline = time.monotonic() + timeout_s

    lockstep = getattr(node, "lockstep", False)
    tolerance_m = LOCKSTEP_START_TOLERANCE_M if lockstep else START_TOLERANCE_M
    speed_mps = LOCKSTEP_START_SPEED_MPS if lockstep else START_SPEED_MPS

    def settled() -> bool:  # at the start position and stopped: the simulation starts there, at rest
        tel = driver.telemetry
        return tel is not None and float(np.linalg.norm(tel.position_m - start_m)) <= tolerance_m \
            and float(np.linalg.norm(tel.velocity_mps)) <= speed_mps

    while not settled() and time.monotonic() < deadline and not (stop and stop.is_set()):
        time.sleep(0.02)
    if lockstep:
        driver.lockstep_step(0.0)
    return time.monotonic() - t0


def _flying(driver: MavlinkMotionDriver, stop: threading.Event | None, wait_s: float = 1.5) -> bool:
    """Armed and in the air, once telemetry and the landed state have had time to arrive."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not (stop and stop.is_set()):
        if driver.telemetry is not None and driver.landed_state != mavlink2.MAV_LANDED_STATE_UNDEFINED:
            break
        time.sleep(0.02)
    return driver.in_air()
