"""The flight protocol: configuration, setpoints, state and the backend interface.

World frame: x, y horizontal, z up (ENU-like), metres and SI units throughout. A policy commands
*setpoints* with the meaning of MAVLink ``SET_POSITION_TARGET_LOCAL_NED`` (a velocity or a position
target, here expressed in our z-up frame), never rotor speeds, so that an action means the same
thing in simulation and on a real drone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from swarm_env.errors import ActionError, ScenarioError, field_error

MODE_VELOCITY = 0
MODE_POSITION = 1
SETPOINT_MODES = (MODE_VELOCITY, MODE_POSITION)

GRAVITY_MPS2 = 9.81

if hasattr(np, "vecdot"):  # numpy >= 2.0: a gufunc, about twice as fast as einsum on small arrays
    row_dot = np.vecdot
else:  # pragma: no cover - numpy 1.x

    def row_dot(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Dot product over the last axis."""
        return np.einsum("...i,...i->...", a, b, out=out)


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _positive_finite(field: str, value: Any) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise field_error(field, value, "a finite number > 0")
    return float(value)


def _bool_vector(field: str, value: Any) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim != 1:
        raise field_error(field, f"array of shape {array.shape}", "a 1-D array of bools, one per node")
    if array.dtype != bool:
        integral = np.issubdtype(array.dtype, np.integer)
        if not (integral and np.isin(array, (0, 1)).all()):
            raise field_error(field, f"array of dtype {array.dtype}", "bools (True/False or 0/1)")
    return _readonly(array.astype(bool, copy=True))


def _float_matrix(field: str, value: Any, shape: tuple[int, ...], cls: type = ScenarioError) -> np.ndarray:
    """Return a finite float64 copy of ``value`` with exactly ``shape``, or raise naming ``field``."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise field_error(field, value, f"a numeric array of shape {shape}", cls) from None
    if array.shape != shape:
        raise field_error(field, f"array of shape {array.shape}", f"a numeric array of shape {shape}", cls)
    if not np.isfinite(array).all():
        raise field_error(field, "an array with NaN or inf", "finite numbers", cls)
    return array


@dataclass(frozen=True, eq=False)
class FlightConfig:
    """What a flight backend needs to know about the swarm and the room.

    ``hold`` nodes hover at their initial position and ignore setpoints (the paper's hold mode);
    ``static`` nodes are ground nodes: never simulated as aircraft, never moving. Arrays are stored as
    read-only copies; equality is identity (``eq=False``) because numpy arrays have no truth value.
    """

    bounds_min_m: np.ndarray
    bounds_max_m: np.ndarray
    hold: np.ndarray
    static: np.ndarray
    max_speed_mps: float = 1.0
    max_accel_mps2: float = 2.0
    min_separation_m: float = 1.0
    physics_hz: float = 240.0

    def __post_init__(self) -> None:
        lo = _float_matrix("FlightConfig.bounds_min_m", self.bounds_min_m, (3,))
        hi = _float_matrix("FlightConfig.bounds_max_m", self.bounds_max_m, (3,))
        if not (hi > lo).all():
            raise field_error("FlightConfig.bounds_max_m", hi.tolist(), f"> bounds_min_m {lo.tolist()} on every axis")
        hold = _bool_vector("FlightConfig.hold", self.hold)
        static = _bool_vector("FlightConfig.static", self.static)
        if hold.shape != static.shape:
            raise field_error(
                "FlightConfig.static", f"{static.shape[0]} entries", f"{hold.shape[0]} entries, like hold"
            )
        if hold.shape[0] == 0:
            raise field_error("FlightConfig.hold", "0 entries", "at least one node")
        object.__setattr__(self, "bounds_min_m", _readonly(lo))
        object.__setattr__(self, "bounds_max_m", _readonly(hi))
        object.__setattr__(self, "hold", hold)
        object.__setattr__(self, "static", static)
        for name in ("max_speed_mps", "max_accel_mps2", "physics_hz"):
            object.__setattr__(self, name, _positive_finite(f"FlightConfig.{name}", getattr(self, name)))
        sep = self.min_separation_m
        if not (isinstance(sep, (int, float, np.floating)) and math.isfinite(sep) and sep >= 0):
            raise field_error("FlightConfig.min_separation_m", sep, "a finite number >= 0")
        object.__setattr__(self, "min_separation_m", float(sep))

    @property
    def num_nodes(self) -> int:
        return int(self.hold.shape[0])

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def free(self) -> np.ndarray:
        """Nodes that follow setpoints: flying and not in hold mode."""
        return ~self.hold & ~self.static

    @property
    def flying(self) -> np.ndarray:
        """Nodes simulated as aircraft (hold-mode nodes fly too: they hover)."""
        return ~self.static

    def validate_initial_positions(self, initial_positions_m: Any) -> np.ndarray:
        """Check shape and finiteness; flying nodes must start inside the bounds box."""
        positions = _float_matrix("initial_positions_m", initial_positions_m, (self.num_nodes, 3))
        inside = ((positions >= self.bounds_min_m) & (positions <= self.bounds_max_m)).all(axis=1)
        bad = np.flatnonzero(self.flying & ~inside)
        if bad.size:
            raise field_error(
                f"initial_positions_m[{int(bad[0])}]",
                positions[bad[0]].tolist(),
                f"a point inside bounds [{self.bounds_min_m.tolist()}, {self.bounds_max_m.tolist()}]",
            )
        return positions


@dataclass(frozen=True, eq=False)
class FlightSetpoints:
    """One setpoint per node: ``mode`` 0 = velocity (m/s), 1 = position (m); ``value`` is (N, 3).

    Validated on construction (finite values, known modes, matching shapes); the backend checks N.
    Hold and static nodes' rows are ignored.
    """

    mode: np.ndarray
    value: np.ndarray

    def __post_init__(self) -> None:
        mode = np.asarray(self.mode)
        if mode.ndim != 1:
            raise field_error(
                "FlightSetpoints.mode",
                f"array of shape {mode.shape}",
                "a 1-D array, one entry per node",
                ActionError,
            )
        if not (np.issubdtype(mode.dtype, np.integer) or mode.dtype == bool) or not np.isin(mode, SETPOINT_MODES).all():
            shown = mode.tolist() if mode.size <= 8 else f"array with values {np.unique(mode)[:8].tolist()}"
            raise field_error("FlightSetpoints.mode", shown, "integers 0 (velocity) or 1 (position)", ActionError)
        value = _float_matrix("FlightSetpoints.value", self.value, (mode.shape[0], 3), ActionError)
        object.__setattr__(self, "mode", _readonly(mode.astype(np.int8, copy=True)))
        object.__setattr__(self, "value", _readonly(value))

    @classmethod
    def velocities(cls, velocities_mps: Any) -> FlightSetpoints:
        """Velocity setpoints for every node."""
        value = np.asarray(velocities_mps, dtype=np.float64)
        return cls(np.zeros(value.shape[0] if value.ndim else 0, np.int8), value)

    @classmethod
    def positions(cls, positions_m: Any) -> FlightSetpoints:
        """Position setpoints for every node."""
        value = np.asarray(positions_m, dtype=np.float64)
        return cls(np.ones(value.shape[0] if value.ndim else 0, np.int8), value)

    @property
    def num_nodes(self) -> int:
        return int(self.mode.shape[0])

    def check_num_nodes(self, num_nodes: int) -> None:
        if self.num_nodes != num_nodes:
            raise field_error(
                "FlightSetpoints.mode",
                f"{self.num_nodes} entries",
                f"{num_nodes} entries, one per node",
                ActionError,
            )


@dataclass(frozen=True, eq=False)
class FlightState:
    """A snapshot of the swarm; arrays are read-only copies owned by the snapshot."""

    positions_m: np.ndarray
    velocities_mps: np.ndarray
    attitude_rpy_rad: np.ndarray
    time_s: float


@runtime_checkable
class FlightBackend(Protocol):
    """What the environment and the MAVLink emulator need from a flight simulator."""

    def reset(self, initial_positions_m: np.ndarray, rng: np.random.Generator) -> FlightState:
        """Place every node at rest at its initial position; hover setpoints for all."""
        ...

    def apply(self, setpoints: FlightSetpoints) -> None:
        """Replace the setpoints; they are held until the next ``apply``."""
        ...

    def advance(self, dt_s: float) -> FlightState:
        """Integrate ``dt_s`` of simulated time at ``physics_hz`` and return the new state."""
        ...

    def state(self) -> FlightState: ...

    def close(self) -> None: ...


class SubstepClock:
    """Integer physics step counter, so that ``time_s`` never drifts from many float additions.

    ``advance(dt)`` runs the number of whole physics steps that brings the step count closest to the
    requested total time; a dt that is not a multiple of the physics step is carried over, not lost.
    """

    def __init__(self, physics_hz: float) -> None:
        self.physics_hz = physics_hz
        self.steps = 0
        self._requested_s = 0.0

    def reset(self) -> None:
        self.steps = 0
        self._requested_s = 0.0

    def steps_for(self, dt_s: Any) -> int:
        ok = isinstance(dt_s, (int, float, np.floating, np.integer)) and not isinstance(dt_s, bool)
        if not (ok and math.isfinite(dt_s) and dt_s >= 0):
            raise field_error("dt_s", dt_s, "a finite number >= 0 (seconds)", ActionError)
        self._requested_s += float(dt_s)
        target = math.floor(self._requested_s * self.physics_hz + 0.5)
        n = max(target - self.steps, 0)
        self.steps += n
        return n

    @property
    def time_s(self) -> float:
        return self.steps / self.physics_hz


def quaternion_to_rpy(quat_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (Z-Y-X intrinsic, like PyBullet's getEulerFromQuaternion) for (N, 4) x,y,z,w."""
    x, y, z, w = quat_xyzw[:, 0], quat_xyzw[:, 1], quat_xyzw[:, 2], quat_xyzw[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack((roll, pitch, yaw), axis=1)


def make_state(positions: np.ndarray, velocities: np.ndarray, rpy: np.ndarray, time_s: float) -> FlightState:
    return FlightState(
        _readonly(np.array(positions, dtype=np.float64)),
        _readonly(np.array(velocities, dtype=np.float64)),
        _readonly(np.array(rpy, dtype=np.float64)),
        float(time_s),
    )
