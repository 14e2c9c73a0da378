"""Batched kinematic flight equals one `KinematicBackend` per world (the independent reference),
including the safety layer's wall and separation projections."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.batched.flight import BatchedKinematicFlight
from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.flight.base import FlightConfig, FlightSetpoints
from swarm_env.flight.kinematic import KinematicBackend

B = 6


def _config(sc) -> FlightConfig:
    """The flight config the env builds for a scenario (swarm_env.environment.world)."""
    return FlightConfig(
        bounds_min_m=np.asarray(sc.bounds.min_m, dtype=float), bounds_max_m=np.asarray(sc.bounds.max_m, dtype=float),
        hold=np.array([nd.hold for nd in sc.nodes], dtype=bool), static=np.array([nd.static for nd in sc.nodes]),
        max_speed_mps=sc.flight.max_speed_mps, max_accel_mps2=sc.flight.max_accel_mps2,
        min_separation_m=sc.flight.min_separation_m, physics_hz=20.0)


def _scenario(name):
    if name == "swarm24_moving":
        return swarm_env.scenarios.swarm(24, seed=1, hold_endpoints=False)
    return swarm_env.scenarios.get(name)


def _start(sc, cfg, rng):
    """Start positions jittered per world, kept inside the safe box and apart."""
    lo, hi = cfg.bounds_min_m + 0.6, cfg.bounds_max_m - 0.6
    base = np.clip(sc.initial_positions_m(), lo, hi)
    return np.clip(base[None] + rng.normal(0.0, 0.05, (B, sc.num_nodes, 3)), lo, hi)


@pytest.mark.parametrize("name", ["s5", "swarm24_moving"])
@pytest.mark.parametrize("pattern", ["random", "mixed", "crowd", "walls"])
def test_batched_flight_equals_a_kinematic_backend_per_world(name, pattern):
    """random: setpoints anywhere; mixed: toward one point or fast anywhere; crowd: everyone to one
    point (separation binds, several projection rounds); walls: everyone out through the walls."""
    sc = _scenario(name)
    cfg = _config(sc)
    rng = np.random.default_rng(11)
    start = _start(sc, cfg, rng)
    batched = BatchedKinematicFlight(cfg, B)
    batched.reset(start)
    singles = [KinematicBackend(cfg) for _ in range(B)]
    for k, single in enumerate(singles):
        single.reset(start[k], np.random.default_rng(0))
    n = sc.num_nodes
    centre = 0.5 * (cfg.bounds_min_m + cfg.bounds_max_m)
    projected = 0
    for period in range(12):
        mode = rng.integers(0, 2, (B, n))
        if pattern == "mixed":
            value = np.where(mode[..., None] == 1, centre + rng.normal(0, 0.3, (B, n, 3)),
                             rng.normal(0, 3.0, (B, n, 3)))
        elif pattern == "crowd":
            mode[:] = 1
            value = centre + rng.normal(0, 0.2, (B, n, 3))
        elif pattern == "walls":
            mode[:] = 0
            value = 3.0 * (batched.positions_m - centre) + rng.normal(0, 0.5, (B, n, 3))
        else:
            value = np.where(mode[..., None] == 1, rng.uniform(cfg.bounds_min_m - 1, cfg.bounds_max_m + 1, (B, n, 3)),
                             rng.normal(0, 1.0, (B, n, 3)))
        batched.apply(mode, value)
        batched.advance(1.0)
        for k, single in enumerate(singles):
            single.apply(FlightSetpoints(mode[k].astype(np.int8), value[k]))
            state = single.advance(1.0)
            np.testing.assert_allclose(batched.positions_m[k], state.positions_m, rtol=0, atol=1e-12,
                                       err_msg=f"world {k} period {period}")
            np.testing.assert_allclose(batched.velocities_mps[k], state.velocities_mps, rtol=0, atol=1e-12)
        projected += int(np.isfinite(batched.safety.pair_gap0).sum())
    assert batched.time_s == pytest.approx(12.0)
    if pattern in ("mixed", "crowd"):  # the crowd came close: pairs entered the Verlet lists
        assert projected > 0
        d = batched.positions_m[:, :, None] - batched.positions_m[:, None]
        dist = np.sqrt((d ** 2).sum(-1)) + np.eye(n) * 1e9
        assert dist.min() > 0.9 * sc.flight.min_separation_m  # and were kept apart


def test_batched_flight_bad_input_names_the_field():
    sc = swarm_env.scenarios.get("s5")
    cfg = _config(sc)
    with pytest.raises(SwarmEnvError, match="num_worlds"):
        BatchedKinematicFlight(cfg, 0)
    flight = BatchedKinematicFlight(cfg, 2)
    with pytest.raises(ActionError, match=r"initial_positions_m\.shape"):
        flight.reset(np.zeros((3, sc.num_nodes, 3)))
    flight.reset(np.repeat(sc.initial_positions_m()[None], 2, axis=0))
    with pytest.raises(ActionError, match="mode"):
        flight.apply(np.full((2, sc.num_nodes), 2), np.zeros((2, sc.num_nodes, 3)))
    with pytest.raises(ActionError, match="value"):
        flight.apply(np.zeros((2, sc.num_nodes), int), np.full((2, sc.num_nodes, 3), np.nan))
