"""Safety layer shared by every flight backend: geofence and separation on commanded motion.

Two stages, one implementation for both backends:

1. ``sanitize`` (on ``apply``): position setpoints are clamped into the *safe box*, the bounds shrunk
   by ``wall_margin_m`` (default 0.5 m; see the end of this docstring); velocity
   setpoints are clipped to ``max_speed_mps``.
2. ``filter_velocity`` (every physics sub-step, on the velocity command that the position loop or a
   velocity setpoint produced): barrier constraints on the velocity of every *free* node (flying, not
   in hold mode). Hold and static nodes are obstacles and are never altered.

   * Walls: per axis, the outward speed toward a face of the safe box is at most ``B(gap)``, where
     gap is the distance to that face. ``B(gap) = min(k gap, sqrt(2 a_b gap))`` is zero at the face
     and negative beyond it, so a node outside the safe box is pushed back in and the velocity
     component along the wall normal is zero at the margin.
   * Separation: for a pair at distance d with unit vector n from j to i and gap = d - d_sep, node i
     may approach j at most ``A(gap)``, i.e. ``v_i . n >= -A(gap)``. Against an obstacle
     ``A = B(gap)``; between two free nodes each takes half of a pair barrier in which both brake,
     ``A = min(k gap / 2, sqrt(a_b gap))``. The closing speed of a pair is then at most
     ``min(k gap, sqrt(4 a_b gap))`` (``B`` against an obstacle): the gap decays no faster than
     exponentially at rate k near contact and follows a braking curve further out, so it never
     crosses zero. When gap < 0 (nodes start too close) the constraint demands a separating speed:
     the push-apart.

   Constraints are imposed by iterated projection (remove the violating component along each
   normal, clip to the box and the speed limit; a few rounds). A node still infeasible after the
   last round has its velocity scaled toward zero until its constraints hold (zero satisfies every
   separation constraint with gap >= 0, and the safe box contains it). A pushed-back node's speed
   is capped at ``max_speed_mps`` too.

Candidate pairs come from a Verlet list: pairs within the activation distance plus a skin, rebuilt
only when some node has moved more than half the skin. The smallest pair gap and wall gap at the
rebuild, minus what the nodes can have moved since, tell exactly when no constraint can bind, so
while nothing is close the per-step cost is one displacement check. The list is built densely for
small swarms and with a k-d tree (scipy) for large ones.

The wall margin (0.5 m) is the geofence's guard band: setpoints stay 0.5 m inside the bounds, so
the PyBullet airframe (0.59 m rotor span) and its tracking error stay inside the room.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env.flight.base import MODE_POSITION, FlightConfig, FlightSetpoints, row_dot

DEFAULT_WALL_MARGIN_M = 0.5
DEFAULT_BARRIER_GAIN_PER_S = 2.0
DENSE_PAIR_SEARCH_MAX_NODES = 256


def limit_norm(vectors: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale rows of (N, 3) down to at most ``max_norm`` (direction kept), in place; returns it."""
    sq = row_dot(vectors, vectors)
    limit_sq = max_norm * max_norm
    if (sq > limit_sq).any():
        vectors *= np.where(sq > limit_sq, max_norm / np.sqrt(np.maximum(sq, limit_sq)), 1.0)[:, None]
    return vectors


class SafetyFilter:
    """Geofence and separation constraints on the commanded velocity of the free nodes."""

    def __init__(
        self,
        config: FlightConfig,
        wall_margin_m: float = DEFAULT_WALL_MARGIN_M,
        separation_buffer_m: float = 0.0,
        barrier_gain_per_s: float = DEFAULT_BARRIER_GAIN_PER_S,
        braking_accel_mps2: float | None = None,
        iterations: int = 4,
        skin_m: float = 0.5,
    ) -> None:
        self.config = config
        self.wall_margin_m = float(wall_margin_m)
        self.safe_min_m = config.bounds_min_m + self.wall_margin_m
        self.safe_max_m = config.bounds_max_m - self.wall_margin_m
        if not (self.safe_max_m > self.safe_min_m).all():
            from swarm_env.errors import field_error

            size = (config.bounds_max_m - config.bounds_min_m).tolist()
            raise field_error(
                "FlightConfig.bounds_max_m",
                f"a box of size {size} m",
                f"a box larger than 2 x the wall margin ({self.wall_margin_m} m) on every axis",
            )
        self.separation_m = config.min_separation_m + float(separation_buffer_m)
        self.gain_per_s = float(barrier_gain_per_s)
        self.braking_accel_mps2 = float(
            0.5 * config.max_accel_mps2 if braking_accel_mps2 is None else braking_accel_mps2
        )
        self.max_speed_mps = config.max_speed_mps
        self.iterations = int(iterations)
        self.skin_m = float(skin_m)
        self.free = config.free.copy()
        self.free_index = np.flatnonzero(self.free)
        # gap below which a constraint can bind (its allowed speed drops under max speed)
        k, a_b, v_max = self.gain_per_s, self.braking_accel_mps2, self.max_speed_mps
        self._pair_bind_gap_m = max(2.0 * v_max / k, v_max * v_max / a_b)
        self._pair_reach_m = self.separation_m + self._pair_bind_gap_m
        self._pair_reach_sq = self._pair_reach_m**2
        self._wall_reach_m = max(v_max / k, v_max * v_max / (2.0 * a_b))
        self._rebuild_threshold_m = 0.5 * self.skin_m / math.sqrt(3.0)
        # smallest pair gap and wall gap at the last rebuild: with every node within d of where it
        # was, no pair gap has shrunk by more than 2 d and no wall gap by more than d, so whole
        # stages can be skipped exactly while nothing is close
        self._pair_gap0_m = math.inf
        self._wall_gap0_m = math.inf
        self._ref_positions: np.ndarray | None = None
        if config.num_nodes > DENSE_PAIR_SEARCH_MAX_NODES:
            from scipy.spatial import cKDTree  # imported here: only large swarms pay for scipy.spatial

            self._kdtree = cKDTree
        empty_index = np.empty(0, dtype=np.intp)
        self._src = self._oth = self._touched = self._src_local = self._src_local_xyz = empty_index
        self._linear_coef = self._sqrt_coef = np.empty(0)
        # wall limits are computed for all rows at once; hold and static rows get infinitely far
        # faces so that their limits never bind
        n = config.num_nodes
        fixed = ~self.free[:, None]
        self._face_max = np.where(fixed, np.inf, self.safe_max_m)
        self._face_min = np.where(fixed, -np.inf, self.safe_min_m)
        # with k v_max <= 2 a_b the braking branch of B is never below v_max where the linear one
        # is, so B(gap) = min(k gap, v_max) and the limits are affine in the position
        self._walls_linear = k * v_max <= 2.0 * a_b
        self._k_face_max = k * self._face_max
        self._k_face_min = k * self._face_min
        self._wall_upper = np.zeros((n, 3))
        self._wall_lower = np.zeros((n, 3))
        self._k_pos = np.zeros((n, 3))

    # -- barrier ---------------------------------------------------------------------------------
    def barrier(self, gap_m: np.ndarray) -> np.ndarray:
        """Largest allowed speed toward a wall (or an obstacle) at a gap: min(k gap, sqrt(2 a_b gap)).

        Equal to k gap (negative: move away) when the gap is negative.
        """
        return np.minimum(self.gain_per_s * gap_m, np.sqrt((2.0 * self.braking_accel_mps2) * np.maximum(gap_m, 0.0)))

    # -- stage 1: on apply -----------------------------------------------------------------------
    def clamp_positions(self, positions_m: np.ndarray) -> np.ndarray:
        return np.clip(positions_m, self.safe_min_m, self.safe_max_m)

    def sanitize(self, setpoints: FlightSetpoints) -> tuple[np.ndarray, np.ndarray]:
        """Return (is_position (N,) bool, value (N, 3)): positions clamped, velocities speed-limited."""
        is_position = setpoints.mode == MODE_POSITION
        value = np.array(setpoints.value, dtype=np.float64)
        value[is_position] = self.clamp_positions(value[is_position])
        velocity_rows = ~is_position
        value[velocity_rows] = limit_norm(value[velocity_rows], self.max_speed_mps)
        return is_position, value

    # -- stage 2: every sub-step -----------------------------------------------------------------
    @property
    def pair_reach_m(self) -> float:
        """Distance beyond which no pair constraint can bind (separation + the braking gap)."""
        return self._pair_reach_m

    def reset(self) -> None:
        """Forget the pair list (positions jumped)."""
        self._ref_positions = None
        self._pair_gap0_m = self._wall_gap0_m = math.inf

    def _rebuild(self, positions_m: np.ndarray) -> None:
        self._ref_positions = positions_m.copy()
        self._moved = np.empty_like(positions_m)
        free_pos = positions_m[self.free_index]
        wall_gaps = np.concatenate((free_pos - self.safe_min_m, self.safe_max_m - free_pos), axis=1)
        self._wall_gap0_m = float(wall_gaps.min()) if wall_gaps.size else math.inf
        radius = self._pair_reach_m + self.skin_m
        n = positions_m.shape[0]
        if n <= DENSE_PAIR_SEARCH_MAX_NODES:
            diff = positions_m[:, None, :] - positions_m[None, :, :]
            dist_sq = np.einsum("ijk,ijk->ij", diff, diff)
            i, j = np.nonzero(np.triu(dist_sq < radius * radius, k=1))
        else:
            pairs = self._kdtree(positions_m).query_pairs(radius, output_type="ndarray")
            order = np.lexsort((pairs[:, 1], pairs[:, 0]))  # deterministic order
            i, j = pairs[order, 0], pairs[order, 1]
        free = self.free
        keep_i = free[i]
        keep_j = free[j]
        # directed constraints (constrained node, other node): allowed approach speed
        # min(lin * gap, sqrt(sq * gap)); free pair: (k/2, a_b); against an obstacle: (k, 2 a_b)
        src = np.concatenate((i[keep_i], j[keep_j]))
        self._oth = np.concatenate((j[keep_i], i[keep_j]))
        other_free = free[self._oth]
        self._linear_coef = np.where(other_free, 0.5 * self.gain_per_s, self.gain_per_s)
        self._sqrt_coef = np.where(other_free, self.braking_accel_mps2, 2.0 * self.braking_accel_mps2)
        # the projection works on a compact copy of the constrained nodes' velocities
        self._src = src
        self._touched, self._src_local = np.unique(src, return_inverse=True)
        self._src_local_xyz = (3 * self._src_local[:, None] + np.arange(3)).ravel()
        if src.size:
            d = positions_m[src] - positions_m[self._oth]
            self._pair_gap0_m = float(np.sqrt(row_dot(d, d)).min()) - self.separation_m
        else:
            self._pair_gap0_m = math.inf

    def _displacement_bound(self, positions_m: np.ndarray) -> float:
        """Upper bound on how far any node moved since the last rebuild (rebuilding if too far)."""
        ref = self._ref_positions
        if ref is not None and ref.shape == positions_m.shape:
            moved = np.subtract(positions_m, ref, out=self._moved)
            np.abs(moved, out=moved)
            largest = float(moved.max())
            if largest <= self._rebuild_threshold_m:
                return largest * math.sqrt(3.0)  # |d| <= sqrt(3) max|d_k|
        self._rebuild(positions_m)
        return 0.0

    def _update_wall_limits(self, positions_m: np.ndarray) -> None:
        """Per-axis velocity interval [lower, upper] allowed by the safe box, for every row."""
        upper, lower = self._wall_upper, self._wall_lower
        if self._walls_linear:
            # upper = k (face_max - p), lower = -k (p - face_min) = k face_min - k p
            k_pos = np.multiply(positions_m, self.gain_per_s, out=self._k_pos)
            np.subtract(self._k_face_max, k_pos, out=upper)
            np.subtract(self._k_face_min, k_pos, out=lower)
        else:
            np.subtract(self._face_max, positions_m, out=upper)
            np.minimum(self.barrier(upper), self.max_speed_mps, out=upper)
            np.subtract(positions_m, self._face_min, out=lower)
            np.minimum(self.barrier(lower), self.max_speed_mps, out=lower)
            np.negative(lower, out=lower)

    @staticmethod
    def _clip(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        # np.clip costs several times two ufunc calls on small arrays
        np.maximum(values, lower, out=values)
        return np.minimum(values, upper, out=values)

    def filter_velocity(self, positions_m: np.ndarray, velocity_mps: np.ndarray) -> np.ndarray:
        """Make the free nodes' rows of ``velocity_mps`` (N, 3) safe, in place; returns it.

        ``positions_m`` holds every node (obstacles included); rows of free nodes must already be
        within the speed limit. Rows of hold and static nodes are not touched.
        """
        if self.free_index.size == 0:
            return velocity_mps
        moved = self._displacement_bound(positions_m)
        near_wall = self._wall_gap0_m - moved < self._wall_reach_m
        if near_wall:
            self._update_wall_limits(positions_m)
            outside = self._wall_gap0_m - moved < 0.0
            if outside:
                # a node beyond a face is pushed back at k gap, but never faster than max speed
                np.maximum(self._wall_upper, -self.max_speed_mps, out=self._wall_upper)
                np.minimum(self._wall_lower, self.max_speed_mps, out=self._wall_lower)
            self._clip(velocity_mps, self._wall_lower, self._wall_upper)
            if outside:
                free = self.free_index
                velocity_mps[free] = limit_norm(velocity_mps[free], self.max_speed_mps)
        src = self._src
        if self._pair_gap0_m - 2.0 * moved >= self._pair_bind_gap_m:
            return velocity_mps

        diff = positions_m.take(src, axis=0) - positions_m.take(self._oth, axis=0)
        dist_sq = row_dot(diff, diff)
        # a constraint allows at least max speed (and so cannot bind: |v| <= max speed) beyond reach
        if not np.count_nonzero(dist_sq < self._pair_reach_sq):  # cheaper than .any() on tiny arrays
            return velocity_mps
        dist = np.sqrt(dist_sq)
        normal = diff / np.maximum(dist, 1e-9)[:, None]
        gap = dist - self.separation_m
        allowed = np.minimum(self._linear_coef * gap, np.sqrt(self._sqrt_coef * np.maximum(gap, 0.0)))
        touched = self._touched
        local = self._src_local
        v = velocity_mps.take(touched, axis=0)
        flat_size = v.size
        if near_wall:
            w_lower = self._wall_lower.take(touched, axis=0)
            w_upper = self._wall_upper.take(touched, axis=0)
        for _ in range(self.iterations):
            slack = row_dot(v.take(local, axis=0), normal) + allowed
            deficit = np.maximum(-slack, 0.0)
            if not deficit.any():
                velocity_mps[touched] = v
                return velocity_mps
            # Jacobi step: every violated constraint removes its own deficit along its normal
            v.reshape(-1)[:] += np.bincount(self._src_local_xyz, (normal * deficit[:, None]).reshape(-1), flat_size)
            if near_wall:
                self._clip(v, w_lower, w_upper)
            limit_norm(v, self.max_speed_mps)
        # still infeasible: shrink each such node's velocity toward zero until all of its
        # constraints with a non-negative gap hold (zero satisfies them, and the box contains zero
        # for a node inside the safe box)
        approach = row_dot(v.take(local, axis=0), normal)
        binding = (approach + allowed < -1e-12) & (allowed >= 0.0)
        if binding.any():
            ratio = np.ones(v.shape[0])
            np.minimum.at(ratio, local[binding], allowed[binding] / -approach[binding])
            v *= ratio[:, None]
        velocity_mps[touched] = v
        return velocity_mps
