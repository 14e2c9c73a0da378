"""The on-board separation filter (`pps_bridge.safety.SeparationFilter`) against the simulation's own
barrier (`swarm_env.flight.safety.SafetyFilter`, swarm-wide): each node filtering its own command with
the neighbors' positions gets its row of the swarm-wide result, so a pair flown by two one-vehicle
autopilots moves as the simulation's swarm does."""

from __future__ import annotations

import secrets

import numpy as np
import pytest

from pps_bridge.errors import BridgeError
from pps_bridge.launch import NodeOptions, build_node
from pps_bridge.peer import PeerCodec
from pps_bridge.safety import SeparationFilter
from pps_bridge.swarm import free_base_port
from swarm_env.flight import FlightConfig, FlightSetpoints, make_flight_backend
from swarm_env.flight.base import MODE_POSITION, MODE_VELOCITY
from swarm_env.flight.safety import SafetyFilter

LO, HI = np.array([0.0, 0.0, 0.0]), np.array([15.0, 15.0, 7.0])
LIMITS = {"max_speed_mps": 1.0, "max_accel_mps2": 2.0, "min_separation_m": 1.0}


def _swarm(free, physics_hz=20.0):
    free = np.asarray(free, dtype=bool)
    return FlightConfig(bounds_min_m=LO, bounds_max_m=HI, hold=~free, static=np.zeros(free.size, dtype=bool),
                        physics_hz=physics_hz, **LIMITS)


def _node_filters(free):
    return [SeparationFilter(i, LO, HI, np.asarray(free, dtype=bool), **LIMITS) for i in range(len(free))]


def _per_node(filters, positions, commands):
    out = np.array(commands, dtype=float)
    for i, f in enumerate(filters):
        if f.free[i]:
            others = {j: positions[j] for j in range(len(positions)) if j != i}
            out[i] = f.filter(positions[i], commands[i], others)
    return out


def test_a_pair_each_node_takes_its_half_of_the_simulations_barrier():
    free = [True, True]
    positions = np.array([[5.0, 5.0, 3.0], [6.3, 5.1, 3.0]])  # 1.3 m apart: gap 0.3 m
    commands = np.array([[0.9, 0.0, 0.1], [-0.8, 0.2, 0.0]])  # closing
    swarm = SafetyFilter(_swarm(free)).filter_velocity(positions, commands.copy())
    nodes = _per_node(_node_filters(free), positions, commands)
    np.testing.assert_allclose(nodes, swarm, atol=1e-12)
    # both brake alike: each approaches at most k gap / 2 (k = 2 /s), the pair closes at k gap
    n = (positions[0] - positions[1]) / np.linalg.norm(positions[0] - positions[1])
    gap = np.linalg.norm(positions[0] - positions[1]) - 1.0
    assert nodes[0] @ n == pytest.approx(-gap, abs=1e-9) and nodes[1] @ -n == pytest.approx(-gap, abs=1e-9)
    assert not np.allclose(nodes, commands)


def test_three_vehicles_with_an_obstacle_match_the_swarm_wide_filter():
    free = [True, True, False]  # the third hovers in hold mode: an obstacle, never altered
    positions = np.array([[5.0, 5.0, 3.0], [6.3, 5.2, 3.0], [5.5, 6.4, 3.1]])
    commands = np.array([[0.8, 0.1, 0.0], [-0.7, 0.2, 0.1], [0.0, 0.0, 0.0]])
    swarm = SafetyFilter(_swarm(free)).filter_velocity(positions, commands.copy())
    nodes = _per_node(_node_filters(free), positions, commands)
    np.testing.assert_allclose(nodes, swarm, atol=1e-12)
    assert not np.allclose(swarm[:2], commands[:2])
    # three free vehicles, one near a wall of the room
    free3 = [True, True, True]
    positions3 = np.array([[1.2, 5.0, 3.0], [2.4, 5.3, 3.0], [1.6, 6.2, 3.2]])
    commands3 = np.array([[-0.6, 0.3, 0.0], [-0.9, 0.0, 0.2], [0.2, -0.9, 0.0]])
    swarm3 = SafetyFilter(_swarm(free3)).filter_velocity(positions3, commands3.copy())
    np.testing.assert_allclose(_per_node(_node_filters(free3), positions3, commands3), swarm3, atol=1e-12)


def test_a_pair_flown_by_two_one_vehicle_autopilots_moves_as_the_simulated_swarm():
    """Two emulator-like vehicles (one each, no separation of their own) fed the node filter's velocity
    every physics step fly the path the simulation's swarm flies to the same position targets."""
    free = [True, True]
    start = np.array([[5.0, 5.0, 3.0], [7.2, 5.3, 3.0]])
    targets = np.array([[7.0, 5.1, 3.0], [5.1, 5.4, 3.0]])  # through each other
    swarm = make_flight_backend("kinematic", _swarm(free))
    swarm.reset(start, np.random.default_rng(0))
    swarm.apply(FlightSetpoints(mode=np.full(2, MODE_POSITION), value=targets))
    one = [make_flight_backend("kinematic", FlightConfig(
        bounds_min_m=LO, bounds_max_m=HI, hold=np.array([False]), static=np.array([False]), physics_hz=20.0,
        max_speed_mps=1.0, max_accel_mps2=2.0, min_separation_m=0.0)) for _ in range(2)]
    for i, backend in enumerate(one):
        backend.reset(start[i:i + 1], np.random.default_rng(0))
    filters = _node_filters(free)
    closest = np.inf
    for _ in range(60):  # three control periods at 20 Hz
        positions = np.array([b.state().positions_m[0] for b in one])
        for i, (f, backend) in enumerate(zip(filters, one, strict=True)):
            command = f.position_command(positions[i], targets[i])
            v = f.filter(positions[i], command, {1 - i: positions[1 - i]})
            backend.apply(FlightSetpoints(mode=np.array([MODE_VELOCITY]), value=v[None, :]))
        for backend in one:
            backend.advance(0.05)
        sim = swarm.advance(0.05).positions_m
        bridge = np.array([b.state().positions_m[0] for b in one])
        np.testing.assert_allclose(bridge, sim, atol=1e-9)
        closest = min(closest, float(np.linalg.norm(bridge[0] - bridge[1])))
    assert 1.0 <= closest < 1.3  # the barrier held them apart, close to the separation


def test_bad_input_names_the_field():
    free = np.array([True, True])
    cases = [
        (lambda: SeparationFilter(0, LO, HI, [1, 1], **LIMITS), "separation free"),
        (lambda: SeparationFilter(2, LO, HI, free, **LIMITS), "separation index"),
        (lambda: SeparationFilter(0, LO, [1.0, 2.0], free, **LIMITS), "separation bounds"),
        (lambda: SeparationFilter(0, HI, LO, free, **LIMITS), "separation bounds max"),
        (lambda: SeparationFilter(0, LO, HI, free, 0.0, 2.0, 1.0), "separation max_speed_mps"),
        (lambda: SeparationFilter(0, LO, HI, free, 1.0, float("nan"), 1.0), "separation max_accel_mps2"),
        (lambda: SeparationFilter(0, LO, HI, free, 1.0, 2.0, 0.0), "separation min_separation_m"),
    ]
    f = SeparationFilter(0, LO, HI, free, **LIMITS)
    p = np.array([5.0, 5.0, 3.0])
    cases += [
        (lambda: f.filter([np.nan, 0.0, 0.0], np.zeros(3), {}), "separation position_m"),
        (lambda: f.filter(p, [1.0, 2.0], {}), "separation command_mps"),
        (lambda: f.filter(p, np.zeros(3), {0: p}), "separation neighbor index"),
        (lambda: f.filter(p, np.zeros(3), {5: p}), "separation neighbor index"),
        (lambda: f.filter(p, np.zeros(3), {1: [1.0, np.inf, 0.0]}), "separation neighbor 1 position_m"),
        (lambda: f.position_command(p, "here"), "separation target_m"),
    ]
    for make, field in cases:
        with pytest.raises(BridgeError, match=f"^{field}: got"):
            make()
    with pytest.raises(BridgeError, match=r"^separation_filter: got"):
        build_node(NodeOptions(connection="none", swarm_key=secrets.token_bytes(32), separation_filter="yes"))


def test_beacons_are_authenticated_and_kept_apart_from_the_messages():
    key = secrets.token_bytes(32)
    sender, receiver = PeerCodec(key, 3, 8), PeerCodec(key, 2, 8)
    beacon = receiver.decode(sender.encode(5, np.arange(6, dtype=np.float32), kind="beacon", to=2))
    assert beacon is not None and beacon.kind == "beacon" and beacon.sender == 3
    np.testing.assert_array_equal(beacon.values, np.arange(6))
    assert receiver.decode(sender.encode(5, np.zeros(4, dtype=np.float32), to=2)).kind == "message"
    forged = bytearray(sender.encode(6, np.ones(6, dtype=np.float32), kind="beacon", to=2))
    forged[-1] ^= 1
    assert receiver.decode(bytes(forged)) is None and receiver.counters.forged == 1
    with pytest.raises(BridgeError, match=r"^peer packet kind: got"):
        sender.encode(0, np.zeros(6), kind="ping", to=2)


class _Driver:
    """What the node's separation step uses of the motion driver."""

    def __init__(self, guard, position, velocity=(0.0, 0.0, 0.0)):
        from pps_bridge.motion_driver import VehicleTelemetry

        self.guard = guard
        # received "now" whenever asked (an infinite stamp): never moved on by its velocity
        self.telemetry = VehicleTelemetry(np.asarray(position, dtype=float), np.asarray(velocity, dtype=float),
                                          float("inf"))
        self.sent = []

    def set_position_target(self, p):
        self.sent.append(("position", np.asarray(p, dtype=float)))

    def set_velocity_target(self, v):
        self.sent.append(("velocity", np.asarray(v, dtype=float)))


def test_node_streams_the_filtered_command_only_while_the_barrier_binds():
    from pps_bridge.safety import SetpointGuard

    key = secrets.token_bytes(32)
    node, _ = build_node(NodeOptions(scenario="s5", agent=3, controller="best_response", connection="none",
                                     swarm_key=key, peer_base_port=free_base_port(span=8), num_peers=8))
    try:
        import swarm_env

        scenario = swarm_env.scenarios.get("s5")
        motion = node.motion  # motion with separation, as the node drives it
        motion.separation = SeparationFilter.for_scenario(scenario, 3)
        here = np.array([8.0, 6.5, 3.0])
        motion.driver = _Driver(SetpointGuard(LO + 0.5, HI - 0.5, 1.0), here)
        motion.mission_period = 1
        target = np.array([6.0, 6.5, 3.0])  # toward R1 (index 2)
        node.neighbors.state = {2: (np.array([6.7, 6.5, 3.0]), np.zeros(3), float("inf"))}
        motion.set_goal("position", target)
        kind, v = motion.driver.sent[-1]
        free = np.array([nd.movable for nd in scenario.nodes])
        positions = np.array([here, [6.7, 6.5, 3.0]])
        command = motion.separation.position_command(here, target)
        swarm = SafetyFilter(FlightConfig(bounds_min_m=LO, bounds_max_m=HI, hold=~free[[3, 2]],
                                          static=np.zeros(2, dtype=bool), **LIMITS)).filter_velocity(
            positions, np.array([command, np.zeros(3)]))
        assert kind == "velocity" and motion.separating
        np.testing.assert_allclose(v, swarm[0], atol=1e-12)
        # the neighbor far away: the autopilot flies the position target itself again
        node.neighbors.state = {2: (np.array([2.0, 2.0, 3.0]), np.zeros(3), float("inf"))}
        assert motion.separation_step(force=False, now=1e12) is False
        kind, p = motion.driver.sent[-1]
        assert kind == "position" and not motion.separating
        np.testing.assert_allclose(p, target)
    finally:
        node.motion.driver = None
        node.close()


def _one_vehicle(position, hz=50.0):
    backend = make_flight_backend("kinematic", FlightConfig(
        bounds_min_m=LO, bounds_max_m=HI, hold=np.array([False]), static=np.array([False]), physics_hz=hz,
        max_speed_mps=1.0, max_accel_mps2=2.0, min_separation_m=0.0))
    backend.reset(np.asarray(position, dtype=float)[None, :], np.random.default_rng(0))
    return backend


def _fly(backend, target, seconds):
    backend.apply(FlightSetpoints(mode=np.array([MODE_POSITION]), value=np.asarray(target, dtype=float)[None, :]))
    return backend.advance(seconds)


def test_latency_compensation_ends_the_period_where_the_simulation_does():
    from pps_bridge.safety import LatencyCompensation

    comp = LatencyCompensation(1.0, 2.0, 1.0, 20.0)
    # at rest on the old target when the decision comes: nothing to make up
    here = np.array([5.0, 5.0, 3.0])
    np.testing.assert_allclose(comp.target(here, np.zeros(3), here, np.zeros(3), [5.8, 5.2, 3.0]), [5.8, 5.2, 3.0])
    # flying toward a far old target: the sample at (p_s, v_s), the decision 0.3 s of flight later
    for new_target, reachable in (([9.0, 5.0, 3.0], True), ([5.0, 6.0, 3.0], False), ([6.9, 4.6, 3.0], True)):
        vehicle = _one_vehicle(here)
        sample = _fly(vehicle, [9.0, 5.0, 3.0], 1.0)  # the old period: moving at 1 m/s along x
        p_s, v_s = sample.positions_m[0].copy(), sample.velocities_mps[0].copy()
        sim = _one_vehicle(here)  # the simulation's vehicle, the same old period, then the new target at once
        _fly(sim, [9.0, 5.0, 3.0], 1.0)
        want = _fly(sim, new_target, 1.0).positions_m[0]
        late = _fly(vehicle, [9.0, 5.0, 3.0], 0.3)  # the decision's latency: still the old target
        moved = comp.target(p_s, v_s, late.positions_m[0], late.velocities_mps[0], new_target)
        plain = _one_vehicle(late.positions_m[0])
        plain._velocities[:] = late.velocities_mps[0]
        uncompensated = _fly(plain, new_target, 1.0).positions_m[0]
        got = _fly(vehicle, moved, 1.0).positions_m[0]
        if reachable:
            assert np.linalg.norm(got - want) < 0.02 < np.linalg.norm(uncompensated - want)
        else:  # turning back at 1 m/s: the accel limit keeps the simulation's end point out of reach
            assert np.linalg.norm(got - want) <= np.linalg.norm(uncompensated - want) + 1e-9
    with pytest.raises(BridgeError, match=r"^latency compensation period_s: got"):
        LatencyCompensation(1.0, 2.0, 0.0)
    with pytest.raises(BridgeError, match=r"^latency compensation target_m: got"):
        comp.target(here, np.zeros(3), here, np.zeros(3), [1.0, 2.0])


def test_filter_and_compensation_flags():
    from pps_bridge.cli import node_parser

    on = node_parser().parse_args(["--agent", "R2"])
    assert on.separation_filter is True and on.latency_compensation is True
    off = node_parser().parse_args(["--agent", "R2", "--no-separation-filter", "--no-latency-compensation"])
    assert off.separation_filter is False and off.latency_compensation is False
    with pytest.raises(BridgeError, match=r"^latency_compensation: got"):
        build_node(NodeOptions(connection="none", swarm_key=secrets.token_bytes(32), latency_compensation=1))
