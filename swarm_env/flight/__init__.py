"""Flight backends behind one small protocol: ``reset``, ``apply(setpoints)``, ``advance(dt)``, ``state()``.

* ``"pybullet"``: quadrotor rigid bodies (our Intel Aero-class URDF) at 240 Hz, driven by rotor
  thrusts from a PX4-like cascaded controller (:mod:`swarm_env.flight.pybullet_backend`).
* ``"kinematic"``: vectorized point masses with speed and acceleration limits
  (:mod:`swarm_env.flight.kinematic`).

Both share the position loop (:mod:`~swarm_env.flight.guidance`) and the safety layer
(:mod:`~swarm_env.flight.safety`), so a setpoint means the same thing on either.
"""

from __future__ import annotations

from swarm_env.errors import field_error
from swarm_env.flight.base import (
    MODE_POSITION,
    MODE_VELOCITY,
    SETPOINT_MODES,
    FlightBackend,
    FlightConfig,
    FlightSetpoints,
    FlightState,
)
from swarm_env.lazy import lazy_submodules

FLIGHT_BACKENDS: tuple[str, ...] = ("pybullet", "kinematic")


def make_flight_backend(name: str, config: FlightConfig) -> FlightBackend:
    """Build the backend called ``name`` (one of :data:`FLIGHT_BACKENDS`) for ``config``."""
    if not isinstance(config, FlightConfig):
        raise field_error("config", type(config).__name__, "a FlightConfig")
    if name == "kinematic":
        from swarm_env.flight.kinematic import KinematicBackend

        return KinematicBackend(config)
    if name == "pybullet":
        from swarm_env.flight.pybullet_backend import PyBulletBackend

        return PyBulletBackend(config)
    raise field_error("flight backend", name, FLIGHT_BACKENDS)


__all__ = [
    "FLIGHT_BACKENDS",
    "MODE_POSITION",
    "MODE_VELOCITY",
    "SETPOINT_MODES",
    "FlightBackend",
    "FlightConfig",
    "FlightSetpoints",
    "FlightState",
    "make_flight_backend",
]

# the other submodules (flight.<name>) are imported on first access
__getattr__, __dir__ = lazy_submodules(__name__, __path__, globals())
