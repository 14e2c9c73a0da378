"""Kinematic point-mass flight for B worlds of one scenario, with the shared safety layer.

Each world is `swarm_env.flight.kinematic.KinematicBackend` with its `SafetyFilter`. The layout is
(B, N, 3) arrays.
- The position loop is the single world's `PositionLoop` with (B, N) leading axes.
- Setpoints are sanitized as `SafetyFilter.sanitize` and `pinned_targets` do.
- Each physics sub-step applies the barrier projection of `SafetyFilter.filter_velocity`.

The single filter skips work while nothing is close. Here the same bookkeeping is kept per world
(reference positions, the smallest wall and pair gaps at the last rebuild), because those
conservative tests decide whether the wall clip and the speed limit run. So every world takes the
branches its single filter takes.

The single filter projects on a Verlet list of candidate pairs. Here the projection runs on every
directed pair of the world, in the list's order: first (i, j) with i < j as i's constraint, then as
j's. A pair outside the list is beyond the reach where a constraint can bind, so it adds exact
zeros. The result equals one `KinematicBackend` per world (tested).
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env.batched.worlds import check_num_worlds
from swarm_env.errors import ActionError, field_error
from swarm_env.flight.base import MODE_POSITION, FlightConfig, SubstepClock, row_dot
from swarm_env.flight.guidance import BRAKING_FRACTION, DEFAULT_POSITION_GAIN_PER_S, PositionLoop
from swarm_env.flight.kernels import trapezoid_step
from swarm_env.flight.safety import DEFAULT_WALL_MARGIN_M, SafetyFilter


def _limit_norm(vectors: np.ndarray, max_norm: float, rows: np.ndarray | None = None) -> np.ndarray:
    """`swarm_env.flight.safety.limit_norm` on (..., 3) rows, in place; ``rows`` (bool, the leading
    shape) limits it to those rows."""
    sq = row_dot(vectors, vectors)
    limit_sq = max_norm * max_norm
    over = sq > limit_sq if rows is None else (sq > limit_sq) & rows
    if over.any():
        vectors *= np.where(over, max_norm / np.sqrt(np.maximum(sq, limit_sq)), 1.0)[..., None]
    return vectors


class BatchedSafetyFilter:
    """`SafetyFilter.filter_velocity` for (B, N, 3) positions and velocity commands."""

    def __init__(self, single: SafetyFilter, num_worlds: int) -> None:
        self.single = single
        s = single
        n = s.config.num_nodes
        self.num_worlds = num_worlds
        self.free = s.free
        self.free_index = s.free_index
        self.max_speed_mps = s.max_speed_mps
        self.separation_m = s.separation_m
        self.iterations = s.iterations
        # the single filter's derived thresholds and faces, taken as it computed them
        self.pair_bind_gap_m = s._pair_bind_gap_m
        self.pair_reach_sq = s._pair_reach_sq
        self.wall_reach_m = s._wall_reach_m
        self.rebuild_threshold_m = s._rebuild_threshold_m
        self.radius_sq = (s.pair_reach_m + s.skin_m) ** 2
        self.walls_linear = s._walls_linear
        self.face_max, self.face_min = s._face_max, s._face_min
        k, a_b = s.gain_per_s, s.braking_accel_mps2
        self.gain_per_s = k
        # every directed constraint of a free node, in the order of the single filter's list
        i, j = np.triu_indices(n, k=1)
        keep_i, keep_j = self.free[i], self.free[j]
        self.src = np.concatenate((i[keep_i], j[keep_j]))
        self.oth = np.concatenate((j[keep_i], i[keep_j]))
        other_free = self.free[self.oth]
        self.linear_coef = np.where(other_free, 0.5 * k, k)
        self.sqrt_coef = np.where(other_free, a_b, 2.0 * a_b)
        self.touched, self.src_local = np.unique(self.src, return_inverse=True)
        self.reset()

    def reset(self) -> None:
        b = self.num_worlds
        self.ref_positions: np.ndarray | None = None
        self.stale = np.zeros(b, dtype=bool)  # worlds whose positions jumped (a world reset): rebuild
        self.wall_gap0 = np.full(b, np.inf)
        self.pair_gap0 = np.full(b, np.inf)
        # the nodes each world's Verlet list constrains (the single filter projects only those rows)
        self.listed = np.zeros((b, self.free.size), dtype=bool)

    def forget(self, worlds: np.ndarray) -> None:
        """Forget the listed worlds' pair lists (their positions jumped), as `SafetyFilter.reset` does."""
        self.stale[np.asarray(worlds, dtype=np.int64)] = True

    def _wall_limits(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.walls_linear:
            k_pos = positions * self.gain_per_s
            return self.gain_per_s * self.face_min - k_pos, self.gain_per_s * self.face_max - k_pos
        upper = np.minimum(self.single.barrier(self.face_max - positions), self.max_speed_mps)
        lower = -np.minimum(self.single.barrier(positions - self.face_min), self.max_speed_mps)
        return lower, upper

    def _displacement_bound(self, positions: np.ndarray) -> np.ndarray:
        """(B,) the single filter's bound on how far a node moved since its world's last rebuild,
        rebuilding the worlds that moved too far (their bound is 0)."""
        b = self.num_worlds
        if self.ref_positions is None:
            rebuild = np.ones(b, dtype=bool)
            self.ref_positions = positions.copy()
            largest = np.zeros(b)
        else:
            largest = np.abs(positions - self.ref_positions).max(axis=(1, 2))
            rebuild = (largest > self.rebuild_threshold_m) | self.stale
            self.stale[:] = False
        if rebuild.any():
            w = np.flatnonzero(rebuild)
            self.ref_positions[w] = positions[w]
            free_pos = positions[w][:, self.free_index]
            gaps = np.concatenate((free_pos - self.single.safe_min_m, self.single.safe_max_m - free_pos), axis=2)
            self.wall_gap0[w] = gaps.min(axis=(1, 2)) if gaps.shape[1] else np.inf
            if self.src.size:
                d = positions[w][:, self.src] - positions[w][:, self.oth]
                dist_sq = row_dot(d, d)
                candidate = dist_sq < self.radius_sq
                dist = np.where(candidate, np.sqrt(dist_sq), np.inf)
                self.pair_gap0[w] = dist.min(axis=1) - self.separation_m
                listed = np.zeros((w.size, self.free.size), dtype=bool)
                rows, cons = np.nonzero(candidate)
                listed[rows, self.src[cons]] = True
                self.listed[w] = listed
            else:
                self.pair_gap0[w] = np.inf
        return np.where(rebuild, 0.0, largest * math.sqrt(3.0))

    def filter_velocity(self, positions: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Make the free nodes' rows of ``velocity`` (B, N, 3) safe, in place; returns it."""
        if self.free_index.size == 0:
            return velocity
        moved = self._displacement_bound(positions)
        near_wall = self.wall_gap0 - moved < self.wall_reach_m
        lower = upper = None
        if near_wall.any():
            w = np.flatnonzero(near_wall)
            lower, upper = self._wall_limits(positions)
            outside = self.wall_gap0 - moved < 0.0
            if outside.any():
                o = outside[:, None, None]
                upper = np.where(o, np.maximum(upper, -self.max_speed_mps), upper)
                lower = np.where(o, np.minimum(lower, self.max_speed_mps), lower)
            velocity[w] = np.minimum(np.maximum(velocity[w], lower[w]), upper[w])
            if outside.any():
                rows = outside[:, None] & self.free[None, :]
                _limit_norm(velocity, self.max_speed_mps, rows)
        check = self.pair_gap0 - 2.0 * moved < self.pair_bind_gap_m
        if not check.any() or self.src.size == 0:
            return velocity
        w = np.flatnonzero(check)
        pos = positions[w]
        diff = pos[:, self.src] - pos[:, self.oth]
        dist_sq = row_dot(diff, diff)
        within = (dist_sq < self.pair_reach_sq).any(axis=1)
        if not within.any():
            return velocity
        w, diff, dist_sq = w[within], diff[within], dist_sq[within]
        dist = np.sqrt(dist_sq)
        normal = diff / np.maximum(dist, 1e-9)[..., None]
        gap = dist - self.separation_m
        allowed = np.minimum(self.linear_coef * gap, np.sqrt(self.sqrt_coef * np.maximum(gap, 0.0)))
        v = velocity[w][:, self.touched]
        listed = self.listed[w][:, self.touched]  # (W, m): rows the single filter would project
        clip = near_wall[w][:, None] & listed
        if clip.any():
            w_lower, w_upper = lower[w][:, self.touched], upper[w][:, self.touched]
        local = self.src_local
        active = np.ones(w.size, dtype=bool)  # worlds still projecting
        m = self.touched.size
        for _ in range(self.iterations):
            slack = row_dot(v[:, local], normal) + allowed
            deficit = np.maximum(-slack, 0.0)
            active &= deficit.any(axis=1)
            if not active.any():
                break
            a = np.flatnonzero(active)
            push = normal[a] * deficit[a][..., None]
            bins = (np.arange(a.size)[:, None] * m + local[None, :]).ravel()  # (world, compact node)
            step = np.stack([np.bincount(bins, push[..., x].ravel(), a.size * m) for x in range(3)],
                            axis=-1).reshape(a.size, m, 3)
            va = v[a] + step
            c = clip[a]
            if c.any():
                va = np.where(c[..., None], np.minimum(np.maximum(va, w_lower[a]), w_upper[a]), va)
            v[a] = _limit_norm(va, self.max_speed_mps, listed[a])
        if active.any():  # still infeasible: shrink each such node toward zero (the single filter's rule)
            a = np.flatnonzero(active)
            approach = row_dot(v[a][:, local], normal[a])
            binding = (approach + allowed[a] < -1e-12) & (allowed[a] >= 0.0)
            ratio = np.ones((a.size, m))
            rows, cons = np.nonzero(binding)
            np.minimum.at(ratio, (rows, local[cons]), allowed[a][rows, cons] / -approach[rows, cons])
            v[a] *= ratio[..., None]
        out = velocity[w]
        out[:, self.touched] = v
        velocity[w] = out
        return velocity


class BatchedKinematicFlight:
    """B point-mass swarms of one scenario; the state is (B, N, 3) positions and velocities."""

    def __init__(self, config: FlightConfig, num_worlds: int,
                 position_gain_per_s: float = DEFAULT_POSITION_GAIN_PER_S,
                 wall_margin_m: float = DEFAULT_WALL_MARGIN_M) -> None:
        self.config = config
        self.num_worlds = check_num_worlds(num_worlds)
        self._single_safety = SafetyFilter(config, wall_margin_m=wall_margin_m)
        self.safety = BatchedSafetyFilter(self._single_safety, self.num_worlds)
        n = config.num_nodes
        self.position_loop = PositionLoop((self.num_worlds, n), position_gain_per_s, config.max_speed_mps,
                                          BRAKING_FRACTION * config.max_accel_mps2)
        self._clock = SubstepClock(config.physics_hz)
        self._max_dv = config.max_accel_mps2 * config.physics_dt_s
        self.positions_m = np.zeros((self.num_worlds, n, 3))
        self.velocities_mps = np.zeros((self.num_worlds, n, 3))
        self._home = np.zeros((self.num_worlds, n, 3))
        self._target_is_position = np.ones((self.num_worlds, n), dtype=bool)
        self._target_value = np.zeros((self.num_worlds, n, 3))

    @property
    def time_s(self) -> float:
        return self._clock.time_s

    def reset(self, initial_positions_m: np.ndarray) -> None:
        """Start every world at rest at its positions (B, N, 3), each checked as the single backend does."""
        pos = np.asarray(initial_positions_m, dtype=np.float64)
        shape = self.positions_m.shape
        if pos.shape != shape:
            raise field_error("initial_positions_m.shape", pos.shape, f"{shape} (world, node, xyz)", ActionError)
        for k in range(self.num_worlds):
            self.config.validate_initial_positions(pos[k])
        self.positions_m[:] = pos
        self.velocities_mps[:] = 0.0
        self._home[:] = pos
        self._set_targets(np.ones(shape[:2], dtype=bool), pos)
        self._clock.reset()
        self.safety.reset()

    def reset_worlds(self, worlds: np.ndarray, initial_positions_m: np.ndarray) -> None:
        """Start only the listed worlds again, at rest at their positions (W, N, 3); the others fly on.
        The physics clock is shared: a world's sub-steps per period do not depend on when it started
        as long as a period is a whole number of physics steps (`BatchedWorld` requires it)."""
        index = np.asarray(worlds, dtype=np.int64).reshape(-1)
        pos = np.asarray(initial_positions_m, dtype=np.float64)
        shape = (index.size, *self.positions_m.shape[1:])
        if pos.shape != shape:
            raise field_error("initial_positions_m.shape", pos.shape, f"{shape} (reset world, node, xyz)", ActionError)
        for row in pos:
            self.config.validate_initial_positions(row)
        self.positions_m[index] = pos
        self.velocities_mps[index] = 0.0
        self._home[index] = pos
        is_position, value = self._target_is_position.copy(), self._target_value.copy()
        is_position[index] = True
        value[index] = pos
        self._set_targets(is_position, value)
        self.safety.forget(index)

    def _set_targets(self, is_position: np.ndarray, value: np.ndarray) -> None:
        self._target_is_position = is_position
        self._target_value = value
        self.position_loop.set_targets(is_position, value)

    def apply(self, mode: np.ndarray, value: np.ndarray) -> None:
        """Setpoints per world: ``mode`` (B, N) 0 velocity / 1 position, ``value`` (B, N, 3); sanitized
        and pinned like `pinned_targets` (hold and static nodes target home)."""
        mode = np.asarray(mode)
        value = np.array(value, dtype=np.float64)
        shape = self.positions_m.shape
        if mode.shape != shape[:2] or not np.isin(mode, (0, 1)).all():
            raise field_error("mode", f"{mode.dtype}{mode.shape}", f"0 (velocity) or 1 (position), shape {shape[:2]}",
                              ActionError)
        if value.shape != shape or not np.isfinite(value).all():
            raise field_error("value", f"shape {value.shape}", f"finite, shape {shape}", ActionError)
        is_position = mode == MODE_POSITION
        safe = self._single_safety
        value = np.where(is_position[..., None], np.clip(value, safe.safe_min_m, safe.safe_max_m), value)
        _limit_norm(value, safe.max_speed_mps, ~is_position)
        fixed = ~self.config.free
        is_position[:, fixed] = True
        value[:, fixed] = self._home[:, fixed]
        self._set_targets(is_position, value)

    def advance(self, dt_s: float) -> None:
        for _ in range(self._clock.steps_for(dt_s)):
            self._substep()

    def _substep(self) -> None:
        p, v = self.positions_m, self.velocities_mps
        command = self.position_loop.velocity_command(p)
        self.safety.filter_velocity(p, command)
        if not p.flags.c_contiguous:  # the step writes the positions through a (B·N, 3) view
            p = self.positions_m = np.ascontiguousarray(p)
        v_new = np.empty(v.shape)
        trapezoid_step(p.reshape(-1, 3), v.reshape(-1, 3), np.ascontiguousarray(command).reshape(-1, 3),
                       self._max_dv, 0.5 * self.config.physics_dt_s, v_new.reshape(-1, 3))
        self.velocities_mps = v_new
