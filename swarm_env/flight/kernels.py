"""The kinematic flight's per-sub-step loops, compiled (numba), for one world's (N, 3) rows or a
batch's (B·N, 3) rows: the position loop's velocity command and the acceleration-limited trapezoid
step. `swarm_env.flight.guidance.PositionLoop`, `swarm_env.flight.kinematic.KinematicBackend` and
`swarm_env.batched.flight.BatchedKinematicFlight` call them.

Every value is the one their numpy form gave, operation for operation: a row's squared norm is
(x² + y²) + z², which is what ``np.dot`` with a ones matrix and ``np.vecdot`` return for three
columns (checked on this machine's BLAS, and bit for bit by ``tools.snapshot_check``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def velocity_command(target, positions, speed_limit, saturation, braking_num, velocity, braking_binds,
                     add_velocity, error, command):
    """``PositionLoop.velocity_command`` on (M, 3) rows: e = target − p; the P term e·v_max / max(|e|,
    v_max/K), capped by the braking speed √(2·a_b·|e|) when it binds; plus the velocity setpoint.
    Writes ``error`` and ``command``."""
    for r in range(positions.shape[0]):
        e0 = target[r, 0] - positions[r, 0]
        e1 = target[r, 1] - positions[r, 1]
        e2 = target[r, 2] - positions[r, 2]
        error[r, 0], error[r, 1], error[r, 2] = e0, e1, e2
        distance = np.sqrt((e0 * e0 + e1 * e1) + e2 * e2)
        for c in range(3):
            scale = speed_limit[r, c] / max(distance, saturation[r, c])
            if braking_binds:
                scale = min(scale, np.sqrt(braking_num[r, c] / max(distance, 1e-12)))
            value = error[r, c] * scale
            if add_velocity:
                value += velocity[r, c]
            command[r, c] = value


@njit(cache=True)
def trapezoid_step(positions, velocities, command, max_dv, half_dt, v_new):
    """One physics sub-step on (M, 3) rows: the velocity change limited to ``max_dv`` in norm, then
    the positions advanced by the trapezoid of the old and new velocities (``positions`` in place,
    ``v_new`` written)."""
    for r in range(positions.shape[0]):
        d0 = command[r, 0] - velocities[r, 0]
        d1 = command[r, 1] - velocities[r, 1]
        d2 = command[r, 2] - velocities[r, 2]
        norm = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
        factor = max_dv / max(norm, max_dv)
        n0 = velocities[r, 0] + d0 * factor
        n1 = velocities[r, 1] + d1 * factor
        n2 = velocities[r, 2] + d2 * factor
        positions[r, 0] += (velocities[r, 0] + n0) * half_dt
        positions[r, 1] += (velocities[r, 1] + n1) * half_dt
        positions[r, 2] += (velocities[r, 2] + n2) * half_dt
        v_new[r, 0], v_new[r, 1], v_new[r, 2] = n0, n1, n2
