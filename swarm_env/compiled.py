"""Load every compiled kernel before a run needs it: `warm_up`.

numba compiles a kernel, or loads it from its on-disk cache, on the first call with a new argument
type. Left to the first period that needs it, this adds tens of milliseconds (a cache load) to
seconds (a compile) to that period: harmless offline, but a lost deadline in a real-time run (the
bridge's emulated swarm, a drone stepping its policy). `SwarmWorld` and `BatchedWorld` call `warm_up`
once per process when they are built, so a process pays before its clock starts.

Each call below uses the argument types of the production call (the callers make their inputs
C-contiguous and writable, or, for the radio's gains, read-only float32), so that one signature per
kernel serves the whole run.
"""

from __future__ import annotations

import numpy as np

_WARM = False


def warm_up() -> None:
    """Call each compiled kernel once on tiny inputs (a no-op after the first call in a process)."""
    global _WARM
    if _WARM:
        return
    from swarm_env.environment.observations import _neighbor_positions, _strongest_senders
    from swarm_env.flight.kernels import trapezoid_step, velocity_command
    from swarm_env.network.flow_kernel import run_substeps
    from swarm_env.radio.collisions import _state_products, _weighted_rows
    from swarm_env.radio.obstacles import _add_box_losses
    from swarm_env.wrappers.rl_encode import _mask_reasons, _neighbor_block, _route_facts_rows, _session_block

    i, b = np.int64, np.bool_
    run_substeps(np.zeros((2, 2)), np.array([[1, 0], [1, 0]]), np.ones((2, 2), b),
                 np.ones((2, 2)), 0.1, np.ones((2, 2)), np.ones(2), np.zeros(2, i), np.ones(2, i),
                 np.full((2, 2), np.inf), np.ones(2), 2, np.zeros((2, 2), b))
    _weighted_rows(np.ones((2, 3)), np.ones((1, 3)), np.zeros(2, i), 1)
    _state_products(np.full((2, 1), 0.5), np.array([[False], [True]]))
    gain = np.ones((1, 3, 3), dtype=np.float32)
    gain.setflags(write=False)
    _strongest_senders(gain, 1)
    _neighbor_positions(np.zeros((1, 3, 3)), np.zeros((1, 3, 1), i), np.ones((1, 3, 1), b), np.zeros(3), np.ones(3))
    _route_facts_rows(np.array([[1, -1]]), np.zeros(1, i), np.ones(1, i), 1 << 40)
    vec = np.zeros((1, 40), dtype=np.float32)
    rows = np.zeros((1, 1))
    _neighbor_block(vec, 0, 13, np.zeros((1, 1), i), np.zeros((1, 1), i), rows, np.zeros((1, 1, 3)), np.zeros((1, 3)),
                    rows, rows, np.zeros(1), np.zeros(1), rows, rows, rows, rows, np.zeros((1, 1, 1), np.float32),
                    np.zeros((1, 1), i), np.ones((1, 1), b), 1.0, 1.0)
    _mask_reasons(np.ones((1, 1), b), np.ones((1, 1), b), np.ones((1, 1), b), np.ones((1, 1), b),
                  np.zeros((1, 1, 1), b))
    _session_block(vec, 20, 16, np.ones((1, 1), b), rows, rows, rows, np.zeros((1, 1), i), rows, rows,
                   np.zeros((1, 1), i), 2, np.zeros((1, 1), i), rows, rows, rows, rows, rows, rows, rows, 1.0, 1.0)
    _add_box_losses(np.zeros((2, 2)), np.zeros(1, i), np.ones(1, i), np.zeros(1, i), np.ones(1))
    three = np.zeros((1, 3))
    velocity_command(three, three, three, np.ones((1, 3)), three, three, True, True, three.copy(), three.copy())
    trapezoid_step(three.copy(), three, three, 1.0, 0.5, three.copy())
    _WARM = True
