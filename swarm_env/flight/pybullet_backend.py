"""PyBullet flight backend: quadrotor rigid bodies driven by rotor thrusts at ``physics_hz``.

Per control step (1/120 s by default), for all flying nodes at once (steps 1–2, the outer loop, run
at ``guidance_hz``, 40 Hz by default, like PX4's position controller; the command is held between):

1. velocity command from the setpoints: the shared position P loop
   (:class:`~swarm_env.flight.guidance.PositionLoop`) for position setpoints and hold nodes, the
   (speed-clipped) velocity setpoint otherwise;
2. the shared :class:`~swarm_env.flight.safety.SafetyFilter` (geofence, separation);
3. :class:`~swarm_env.flight.pid.CascadedController`: velocity PID -> thrust vector and attitude ->
   attitude P -> rate PID -> mixer -> four rotor thrusts (k_f w^2, motor lag, clipped) -> the net
   force and torque of those four thrusts and their drag torques on the body;
4. per drone: one ``applyExternalForce`` (net thrust along body z at the centre of mass,
   ``LINK_FRAME``) and one ``applyExternalTorque`` (``LINK_FRAME``), then one ``stepSimulation``;
5. per drone: ``getBasePositionAndOrientation`` and ``getBaseVelocity``, gathered into one array.

Those four PyBullet calls per drone per step are the only per-drone Python work; everything else is
numpy on (M, k) arrays. Engine settings, and why:

* a private ``p.DIRECT`` client per backend (no GUI, several backends can coexist);
* gravity -9.81 z; physics at ``physics_hz`` (240 Hz): the controller runs at ``control_hz``
  (120 Hz by default) and each ``stepSimulation`` integrates ``physics_hz / control_hz`` engine
  sub-steps of 1/physics_hz (``numSubSteps``) with the rotor wrench held over them, as an ESC holds
  its last command (gym-pybullet-drones' CtrlAviary holds it over 5 sub-steps, at 48 Hz control);
  ``control_hz = physics_hz`` runs the cascade at every physics step;
* ``URDF_USE_INERTIA_FROM_FILE``: PyBullet otherwise derives the inertia from the collision box,
  about six times too large for this airframe;
* airframe drag through the engine's multibody linear damping, whose force ``m d (1 + |v|) v`` is
  our drag law with ``d = c / m`` (no Python cost); angular damping 0 (the rate loop damps);
* ``deterministicOverlappingPairs=1`` so the contact order cannot depend on memory layout;
* contacts stay on (drone-drone and drone-ground-node collisions are physical). Solver iterations
  and the other contact settings were measured and left at their defaults: with the safety layer
  keeping bodies apart there are no contacts, and a step costs ~0.8 us per drone whatever they are.

Static (ground) nodes are fixed-base bodies: they collide but are never integrated or read back.
There is no floor body: the geofence keeps drones ``wall_margin_m`` above the box's floor, and
leaving the floor out lets a node start at any height without a contact transient.
"""

from __future__ import annotations

import contextlib
import math
from itertools import chain

import numpy as np

from swarm_env.flight.base import (
    GRAVITY_MPS2,
    FlightConfig,
    FlightSetpoints,
    FlightState,
    SubstepClock,
    make_state,
    quaternion_to_rpy,
)
from swarm_env.flight.guidance import BRAKING_FRACTION, DEFAULT_POSITION_GAIN_PER_S, PositionLoop, pinned_targets
from swarm_env.flight.pid import CascadedController, ControllerGains
from swarm_env.flight.quadrotor_params import QuadrotorParams, default_urdf_path
from swarm_env.flight.safety import DEFAULT_WALL_MARGIN_M, SafetyFilter
from swarm_env.pybullet_import import import_pybullet

p = import_pybullet()  # without its "pybullet build time" console line

# the rigid body lags its velocity setpoint by a fraction of a second; keep this much extra
# distance in the separation barrier so that the *measured* separation holds, not just the command
DEFAULT_SEPARATION_BUFFER_M = 0.1
# the cascade's rate; physics stays at FlightConfig.physics_hz (240 Hz) underneath
DEFAULT_CONTROL_HZ = 120.0
# the outer position loop and safety filter: 40 Hz (PX4 runs position control at ~50 Hz); at 1 m/s a
# command is at most 2.5 cm old, well inside the 0.5 m wall margin and the separation buffer
DEFAULT_GUIDANCE_HZ = 40.0
_ZERO3 = (0.0, 0.0, 0.0)


class PyBulletBackend:
    """Quadrotors in PyBullet under a PX4-like cascade; see the module docstring."""

    def __init__(
        self,
        config: FlightConfig,
        gains: ControllerGains | None = None,
        position_gain_per_s: float = DEFAULT_POSITION_GAIN_PER_S,
        wall_margin_m: float = DEFAULT_WALL_MARGIN_M,
        separation_buffer_m: float = DEFAULT_SEPARATION_BUFFER_M,
        urdf_path: str | None = None,
        control_hz: float = DEFAULT_CONTROL_HZ,
        guidance_hz: float = DEFAULT_GUIDANCE_HZ,
    ) -> None:
        self.config = config
        ratio = config.physics_hz / control_hz if control_hz > 0 else 0.0
        if control_hz <= 0 or ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            from swarm_env.errors import field_error

            allowed = f"physics_hz ({config.physics_hz:g}) divided by an integer >= 1"
            raise field_error("control_hz", control_hz, allowed)
        self.control_hz = float(control_hz)
        self._substeps_per_control = round(ratio)
        if not 0 < guidance_hz <= control_hz:
            from swarm_env.errors import field_error

            raise field_error("guidance_hz", guidance_hz, f"a rate in (0, control_hz = {control_hz:g}] Hz")
        self._control_per_guidance = max(1, round(control_hz / guidance_hz))
        self._guidance_countdown = 0
        self._command = np.zeros((0, 3))
        self.urdf_path = str(urdf_path or default_urdf_path())
        self.params = QuadrotorParams.from_urdf(self.urdf_path)
        # Bullet's multibody damping force is m d (1 + |v|) v: our drag law with d = c / m
        self._linear_damping = self.params.drag_coeff_n_s_per_m / self.params.mass_kg
        max_tilt = (gains or ControllerGains()).max_tilt_rad
        self._check_feasible(config, max_tilt)
        self.gains = gains
        self.position_gain_per_s = float(position_gain_per_s)
        self.safety = SafetyFilter(config, wall_margin_m=wall_margin_m, separation_buffer_m=separation_buffer_m)
        self._clock = SubstepClock(self.control_hz)
        n = config.num_nodes
        self._fly_index = np.flatnonzero(config.flying)
        self._all_fly = self._fly_index.size == n
        self._num_fly = int(self._fly_index.size)
        self.controller = CascadedController(
            self.params, self._num_fly, 1.0 / self.control_hz, config.max_accel_mps2, gains
        )
        self._client = -1
        self._body_ids: list[int] = []
        self._static_ids: list[int] = []
        self.position_loop = PositionLoop(
            n, self.position_gain_per_s, config.max_speed_mps, BRAKING_FRACTION * config.max_accel_mps2
        )
        self._home = np.zeros((n, 3))
        self._positions = np.zeros((n, 3))  # every node; static rows fixed at home
        self._rows = np.zeros((self._num_fly, 13))
        self._ready = False

    @staticmethod
    def _check_feasible(config: FlightConfig, max_tilt_rad: float) -> None:
        """The airframe must be able to produce the configured acceleration."""
        from swarm_env.errors import field_error

        limit = GRAVITY_MPS2 * math.tan(max_tilt_rad)
        if config.max_accel_mps2 > limit:
            raise field_error(
                "FlightConfig.max_accel_mps2",
                config.max_accel_mps2,
                f"at most {limit:.2f} m/s^2 for the pybullet quadrotor (g tan(max tilt))",
            )

    # -- protocol --------------------------------------------------------------------------------
    def reset(self, initial_positions_m: np.ndarray, rng: np.random.Generator) -> FlightState:
        """Rebuild the world from scratch (bitwise repeatable); ``rng`` is unused: nothing is random."""
        positions = self.config.validate_initial_positions(initial_positions_m)
        if self._client < 0 or not p.isConnected(self._client):
            self._client = p.connect(p.DIRECT)
        c = self._client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -GRAVITY_MPS2, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self._substeps_per_control * self.config.physics_dt_s,
            numSubSteps=self._substeps_per_control if self._substeps_per_control > 1 else 0,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        flags = p.URDF_USE_INERTIA_FROM_FILE
        self._body_ids = []
        for k in self._fly_index:
            body = p.loadURDF(
                self.urdf_path, positions[k].tolist(), (0.0, 0.0, 0.0, 1.0), flags=flags, physicsClientId=c
            )
            p.changeDynamics(body, -1, linearDamping=self._linear_damping, angularDamping=0.0, physicsClientId=c)
            self._body_ids.append(body)
        self._static_ids = [
            p.loadURDF(self.urdf_path, positions[k].tolist(), useFixedBase=True, physicsClientId=c)
            for k in np.flatnonzero(self.config.static)
        ]
        self._home[:] = positions
        self._positions[:] = positions
        self.position_loop.set_targets(np.ones(len(positions), dtype=bool), positions)
        self._clock.reset()
        self.safety.reset()
        self.controller.reset()
        self._guidance_countdown = 0
        self._read_state()
        self._ready = True
        return self.state()

    def apply(self, setpoints: FlightSetpoints) -> None:
        self._require_reset()
        self.position_loop.set_targets(*pinned_targets(setpoints, self.safety, self.config, self._home))
        self._guidance_countdown = 0  # follow a new setpoint from the next control step

    def advance(self, dt_s: float) -> FlightState:
        self._require_reset()
        for _ in range(self._clock.steps_for(dt_s)):
            self._substep()
        return self.state()

    def state(self) -> FlightState:
        self._require_reset()
        n = self.config.num_nodes
        velocities = np.zeros((n, 3))
        rpy = np.zeros((n, 3))
        rows = self._rows
        velocities[self._fly_index] = rows[:, 7:10]
        rpy[self._fly_index] = quaternion_to_rpy(rows[:, 3:7])
        return make_state(self._positions, velocities, rpy, self._clock.time_s)

    def close(self) -> None:
        if self._client >= 0 and p.isConnected(self._client):
            p.disconnect(self._client)
        self._client = -1
        self._ready = False

    def __del__(self) -> None:  # a forgotten close() must not leak a physics server
        # at interpreter shutdown pybullet may already be gone
        with contextlib.suppress(Exception):
            self.close()

    # -- diagnostics -----------------------------------------------------------------------------
    def rotor_thrusts_n(self) -> np.ndarray:
        """(M, 4) achieved rotor thrusts of the flying nodes after the last step."""
        return self.controller.mixer.rotor_thrusts_n()

    @property
    def body_ids(self) -> tuple[int, ...]:
        return tuple(self._body_ids)

    @property
    def client_id(self) -> int:
        return self._client

    # -- internals -------------------------------------------------------------------------------
    def _require_reset(self) -> None:
        if not self._ready:
            raise RuntimeError("PyBulletBackend: call reset() first (or the backend was closed)")

    def _read_state(self) -> None:
        c = self._client
        get_pose = p.getBasePositionAndOrientation
        get_vel = p.getBaseVelocity
        rows = []
        append = rows.append
        for body in self._body_ids:
            pos, orn = get_pose(body, c)
            lin, ang = get_vel(body, c)
            append(pos + orn + lin + ang)
        self._rows = np.fromiter(chain.from_iterable(rows), np.float64, 13 * self._num_fly).reshape(-1, 13)
        if self._all_fly:
            # one contiguous copy: the position loop and the safety filter each read it
            np.copyto(self._positions, self._rows[:, 0:3])
        else:
            self._positions[self._fly_index] = self._rows[:, 0:3]

    def _substep(self) -> None:
        if self._guidance_countdown == 0:
            # the outer loop (position P + safety filter) runs at guidance_hz, like PX4's position
            # controller; the velocity/attitude/rate cascade below runs at every control step
            positions = self._positions
            command = self.position_loop.velocity_command(positions)
            self.safety.filter_velocity(positions, command)
            self._command = command if self._all_fly else command[self._fly_index]
            self._guidance_countdown = self._control_per_guidance
        self._guidance_countdown -= 1
        wrench = self.controller.update(self._rows, self._command)

        c = self._client
        apply_force = p.applyExternalForce
        apply_torque = p.applyExternalTorque
        frame = p.LINK_FRAME
        forces = wrench[:, 0:3].tolist()
        torques = wrench[:, 3:6].tolist()
        for body, force, torque in zip(self._body_ids, forces, torques, strict=True):
            apply_force(body, -1, force, _ZERO3, frame, c)
            apply_torque(body, -1, torque, frame, c)
        p.stepSimulation(c)
        self._read_state()
