"""Bad input is rejected with an error that names the field and the values it may take."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import ActionError, ScenarioError, SwarmEnvError
from swarm_env.flight import (
    FLIGHT_BACKENDS,
    FlightBackend,
    FlightConfig,
    FlightSetpoints,
    make_flight_backend,
)
from swarm_env.flight.base import SubstepClock


def config(n: int = 2, **kw: object) -> FlightConfig:
    args: dict[str, object] = dict(
        bounds_min_m=np.array([-5.0, -5.0, 0.0]),
        bounds_max_m=np.array([5.0, 5.0, 4.0]),
        hold=np.zeros(n, dtype=bool),
        static=np.zeros(n, dtype=bool),
    )
    args.update(kw)
    return FlightConfig(**args)  # type: ignore[arg-type]


def test_unknown_backend_lists_the_allowed_names() -> None:
    with pytest.raises(SwarmEnvError) as err:
        make_flight_backend("gazebo", config())
    message = str(err.value)
    assert "gazebo" in message
    for name in FLIGHT_BACKENDS:
        assert repr(name) in message
    assert FLIGHT_BACKENDS == ("pybullet", "kinematic")


@pytest.mark.parametrize("name", FLIGHT_BACKENDS)
def test_backends_follow_the_protocol(name: str) -> None:
    backend = make_flight_backend(name, config())
    try:
        assert isinstance(backend, FlightBackend)
    finally:
        backend.close()


@pytest.mark.parametrize(
    ("kwargs", "field", "allowed"),
    [
        ({"bounds_min_m": np.zeros(2)}, "FlightConfig.bounds_min_m", "shape (3,)"),
        ({"bounds_max_m": [1.0, np.nan, 1.0]}, "FlightConfig.bounds_max_m", "finite"),
        ({"bounds_max_m": np.array([5.0, -6.0, 4.0])}, "FlightConfig.bounds_max_m", "bounds_min_m"),
        ({"hold": np.zeros((2, 1), dtype=bool)}, "FlightConfig.hold", "1-D"),
        ({"hold": np.array([0.5, 1.0])}, "FlightConfig.hold", "bools"),
        ({"static": np.zeros(3, dtype=bool)}, "FlightConfig.static", "2 entries"),
        ({"max_speed_mps": 0.0}, "FlightConfig.max_speed_mps", "> 0"),
        ({"max_accel_mps2": float("inf")}, "FlightConfig.max_accel_mps2", "> 0"),
        ({"physics_hz": -240.0}, "FlightConfig.physics_hz", "> 0"),
        ({"min_separation_m": -1.0}, "FlightConfig.min_separation_m", ">= 0"),
    ],
)
def test_bad_config_names_field_and_allowed(kwargs: dict, field: str, allowed: str) -> None:
    with pytest.raises(ScenarioError) as err:
        config(**kwargs)
    assert field in str(err.value)
    assert allowed in str(err.value)


def test_config_stores_read_only_copies() -> None:
    hold = np.array([True, False])
    cfg = config(hold=hold)
    hold[0] = False
    assert cfg.hold[0]
    with pytest.raises(ValueError):
        cfg.hold[0] = False
    assert cfg.num_nodes == 2
    assert cfg.free.tolist() == [False, True]


def test_box_too_small_for_the_wall_margin() -> None:
    cfg = config(bounds_min_m=np.zeros(3), bounds_max_m=np.array([5.0, 5.0, 0.8]))
    with pytest.raises(ScenarioError, match="wall margin"):
        make_flight_backend("kinematic", cfg)


@pytest.mark.parametrize(
    ("mode", "value", "field", "allowed"),
    [
        (np.array([0, 2]), np.zeros((2, 3)), "FlightSetpoints.mode", "0 (velocity) or 1 (position)"),
        (np.array([0.0, 1.0]), np.zeros((2, 3)), "FlightSetpoints.mode", "0 (velocity) or 1 (position)"),
        (np.zeros((2, 1), np.int8), np.zeros((2, 3)), "FlightSetpoints.mode", "1-D"),
        (np.zeros(2, np.int8), np.zeros((2, 2)), "FlightSetpoints.value", "shape (2, 3)"),
        (np.zeros(2, np.int8), np.array([[0, 0, np.nan], [0, 0, 0]]), "FlightSetpoints.value", "finite"),
        (np.zeros(2, np.int8), np.array([[0, 0, np.inf], [0, 0, 0]]), "FlightSetpoints.value", "finite"),
        (np.zeros(2, np.int8), [["a", 0, 0], [0, 0, 0]], "FlightSetpoints.value", "numeric"),
    ],
)
def test_bad_setpoints_name_field_and_allowed(mode, value, field: str, allowed: str) -> None:
    with pytest.raises(ActionError) as err:
        FlightSetpoints(mode, value)
    assert field in str(err.value)
    assert allowed in str(err.value)


@pytest.mark.parametrize("name", FLIGHT_BACKENDS)
def test_backend_checks_node_count_positions_and_dt(name: str) -> None:
    backend = make_flight_backend(name, config())
    rng = np.random.default_rng(0)
    try:
        with pytest.raises(RuntimeError, match="reset"):
            backend.advance(0.1)
        with pytest.raises(ScenarioError, match="initial_positions_m"):
            backend.reset(np.zeros((3, 3)), rng)
        with pytest.raises(ScenarioError, match=r"initial_positions_m\[1\]"):
            backend.reset(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 9.0]]), rng)
        with pytest.raises(ScenarioError, match="finite"):
            backend.reset(np.array([[0.0, 0.0, 1.0], [0.0, np.nan, 1.0]]), rng)
        backend.reset(np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0]]), rng)
        with pytest.raises(ActionError) as err:
            backend.apply(FlightSetpoints.velocities(np.zeros((3, 3))))
        assert "FlightSetpoints.mode" in str(err.value) and "2 entries" in str(err.value)
        for bad in (-0.1, float("nan"), "1"):
            with pytest.raises(ActionError, match="dt_s"):
                backend.advance(bad)  # type: ignore[arg-type]
    finally:
        backend.close()


def test_static_nodes_may_sit_outside_the_fence() -> None:
    # a ground station outside the room is fine; only aircraft must start inside
    cfg = config(static=np.array([False, True]))
    backend = make_flight_backend("kinematic", cfg)
    state = backend.reset(np.array([[0.0, 0.0, 1.0], [20.0, 0.0, 0.0]]), np.random.default_rng(0))
    assert state.positions_m[1].tolist() == [20.0, 0.0, 0.0]


def test_substep_clock_carries_remainders() -> None:
    clock = SubstepClock(240.0)
    assert clock.steps_for(0.5) == 120
    # 0.001 s is a quarter step: nothing now, the remainder is kept
    assert [clock.steps_for(0.001) for _ in range(4)] == [0, 0, 1, 0]
    assert clock.steps == 121
    assert clock.time_s == pytest.approx(121 / 240)
    assert clock.steps_for(0.0) == 0


def test_setpoint_helpers_and_read_only_values() -> None:
    sp = FlightSetpoints.positions(np.ones((2, 3)))
    assert sp.mode.dtype == np.int8 and sp.mode.tolist() == [1, 1]
    with pytest.raises(ValueError):
        sp.value[0, 0] = 5.0
    assert FlightSetpoints.velocities(np.zeros((4, 3))).mode.tolist() == [0, 0, 0, 0]
    # bools are accepted as modes (False = velocity, True = position)
    assert FlightSetpoints(np.array([True, False]), np.zeros((2, 3))).mode.tolist() == [1, 0]
