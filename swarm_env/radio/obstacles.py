"""Which axis-aligned boxes does the line of sight between two nodes cross?

A box counts for a segment when the segment passes through the box's *interior* with positive
length: grazing a face, an edge or a corner, or ending exactly on a face, does not count. Each
crossed box adds its own NLOS penalty once, however far the segment runs inside it.

Two implementations, deliberately independent:

* :class:`PyBulletObstacleScene` — what the radio model uses. A private ``p.DIRECT`` client that
  holds only static box collision shapes (the flight simulation is a separate client). Facts of
  pybullet 3.2.x it relies on, checked against the installed build:

  - ``rayTestBatch(..., reportHitNumber=h)`` switches to an all-hits query and returns the h-th hit
    (in no particular order, one hit per convex body), or ``-1`` when the ray has fewer hits; so
    repeating the cast with h = 0, 1, 2, … on the rays that still hit enumerates every box;
  - a ray that *starts inside* a box does not report that box; we add those boxes from an exact
    point-in-box test, and take the union by box identity;
  - a batch may hold at most ``MAX_RAY_INTERSECTION_BATCH_SIZE - 1`` rays: at exactly
    ``MAX_RAY_INTERSECTION_BATCH_SIZE`` (16384) the build returns one result too few (list input)
    or none at all (array input), and above it raises. We cast in chunks of 16383 and check the
    result count;
  - boxes keep pybullet's default collision margin (0.001 m); decisions within ~1 mm of a box
    surface may therefore differ from the exact geometry.

* :func:`segment_box_crossings_slab` — the textbook slab method in numpy, exact in floating point,
  used by the tests as the reference (and usable where pybullet is unwanted).

Both return the crossings as a sparse list of ``(segment index, box index)`` pairs, sorted and
unique, so counts and per-box losses follow from ``np.bincount``. pybullet is imported only when a
scene is built, so the pure formulas of this package load without it.
"""

from __future__ import annotations

import contextlib
import weakref

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import field_error
from swarm_env.radio.params import ChannelParams

# segments shorter than this are points: they cross a box only if they lie inside it
_DEGENERATE_LENGTH_M = 1e-9


def validate_boxes(
    box_min_m: ArrayLike, box_max_m: ArrayLike, loss_db: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check box corners (and optional per-box losses; NaN = use the default) and return arrays.

    Raises ScenarioError naming the offending entry, e.g. ``obstacles_max_m[2]``.
    """
    lo = _as_boxes(box_min_m, "obstacles_min_m")
    hi = _as_boxes(box_max_m, "obstacles_max_m")
    if lo.shape != hi.shape:
        raise field_error("obstacles_max_m", hi.shape, f"the shape of obstacles_min_m, {lo.shape}")
    for m in range(lo.shape[0]):
        if not np.all(np.isfinite(lo[m])):
            raise field_error(f"obstacles_min_m[{m}]", lo[m].tolist(), "finite coordinates (m)")
        if not (np.all(np.isfinite(hi[m])) and np.all(hi[m] > lo[m])):
            raise field_error(
                f"obstacles_max_m[{m}]", hi[m].tolist(), f"finite and > obstacles_min_m[{m}] on every axis"
            )
    if loss_db is None:
        losses = np.full(lo.shape[0], np.nan)
    else:
        losses = np.asarray(loss_db, dtype=np.float64).reshape(-1)
        if losses.shape != (lo.shape[0],):
            raise field_error("obstacle_loss_db", losses.shape, f"one value per box, shape ({lo.shape[0]},)")
        for m, value in enumerate(losses):
            if np.isinf(value):
                raise field_error(f"obstacle_loss_db[{m}]", float(value), "a finite loss in dB, or NaN")
    return lo, hi, losses


def _as_boxes(corners_m: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(corners_m, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise field_error(name, arr.shape, "an (M, 3) array of box corners (m)")
    return arr


def resolve_obstacle_losses_db(loss_db: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Per-box NLOS penalty: the box's own value, or ``params.obstacle_loss_db`` where NaN."""
    losses = np.asarray(loss_db, dtype=np.float64).copy()
    losses[np.isnan(losses)] = params.obstacle_loss_db
    return losses


def points_in_boxes(points_m: ArrayLike, box_min_m: ArrayLike, box_max_m: ArrayLike) -> np.ndarray:
    """(P, M) bool: point p lies strictly inside box m (open box, like the crossing rule)."""
    pts = np.asarray(points_m, dtype=np.float64)
    lo = np.asarray(box_min_m, dtype=np.float64)
    hi = np.asarray(box_max_m, dtype=np.float64)
    inside = np.ones((pts.shape[0], lo.shape[0]), dtype=bool)
    for axis in range(3):
        x = pts[:, axis, None]
        inside &= (x > lo[None, :, axis]) & (x < hi[None, :, axis])
    return inside


def segment_box_crossings_slab(
    starts_m: ArrayLike, ends_m: ArrayLike, box_min_m: ArrayLike, box_max_m: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Reference: clip each segment s(t) = a + t·(b − a), t ∈ [0, 1], against each box's slabs.

    The segment crosses the box iff max(0, t_enter) < min(1, t_exit) over the three axes, strict,
    so zero-length contacts do not count. Loops over boxes (M is small), vectorized over segments.
    """
    a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
    lo = np.asarray(box_min_m, dtype=np.float64).reshape(-1, 3)
    hi = np.asarray(box_max_m, dtype=np.float64).reshape(-1, 3)
    direction = b - a
    seg_parts: list[np.ndarray] = []
    box_parts: list[np.ndarray] = []
    for m in range(lo.shape[0]):
        t_enter = np.zeros(a.shape[0])
        t_exit = np.ones(a.shape[0])
        for axis in range(3):
            d = direction[:, axis]
            to_lo = lo[m, axis] - a[:, axis]
            to_hi = hi[m, axis] - a[:, axis]
            moving = d != 0.0
            safe_d = np.where(moving, d, 1.0)
            t1 = to_lo / safe_d
            t2 = to_hi / safe_d
            # a segment parallel to this slab pair is inside it for all t, or for none
            inside_slab = (to_lo < 0.0) & (to_hi > 0.0)
            t_min = np.where(moving, np.minimum(t1, t2), np.where(inside_slab, -np.inf, np.inf))
            t_max = np.where(moving, np.maximum(t1, t2), np.where(inside_slab, np.inf, -np.inf))
            np.maximum(t_enter, t_min, out=t_enter)
            np.minimum(t_exit, t_max, out=t_exit)
        hit = np.flatnonzero(t_enter < t_exit)
        seg_parts.append(hit)
        box_parts.append(np.full(hit.shape, m, dtype=np.intp))
    return _sorted_unique_pairs(seg_parts, box_parts, max(lo.shape[0], 1))


def _sorted_unique_pairs(
    seg_parts: list[np.ndarray], box_parts: list[np.ndarray], num_boxes: int
) -> tuple[np.ndarray, np.ndarray]:
    if not seg_parts:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    codes = np.unique(
        np.concatenate(seg_parts).astype(np.int64) * num_boxes + np.concatenate(box_parts).astype(np.int64)
    )
    return (codes // num_boxes).astype(np.intp), (codes % num_boxes).astype(np.intp)


class PyBulletObstacleScene:
    """Static boxes in a private pybullet DIRECT client, queried with batched multi-hit ray tests."""

    def __init__(self, box_min_m: ArrayLike, box_max_m: ArrayLike, num_threads: int = 0) -> None:
        self.box_min_m, self.box_max_m, _ = validate_boxes(box_min_m, box_max_m)
        self.num_boxes = self.box_min_m.shape[0]
        self.num_threads = int(num_threads)
        self.rays_cast = 0  # running total, for tests and benchmarks
        from swarm_env.pybullet_import import import_pybullet

        p = import_pybullet()  # deferred: only scenes with boxes need it

        self._p = p
        # the largest batch that the build answers correctly (see the module docstring)
        self.ray_batch_size = int(p.MAX_RAY_INTERSECTION_BATCH_SIZE) - 1
        self._client = p.connect(p.DIRECT)
        self._finalizer = weakref.finalize(self, _disconnect, self._client)
        body_ids = []
        for lo, hi in zip(self.box_min_m, self.box_max_m, strict=True):
            shape = p.createCollisionShape(
                p.GEOM_BOX, halfExtents=((hi - lo) / 2.0).tolist(), physicsClientId=self._client
            )
            body_ids.append(
                p.createMultiBody(
                    baseMass=0.0,
                    baseCollisionShapeIndex=shape,
                    basePosition=((hi + lo) / 2.0).tolist(),
                    physicsClientId=self._client,
                )
            )
        # map pybullet body id -> box index (ids are small non-negative integers)
        self._box_of_body = np.full(max(body_ids, default=-1) + 1, -1, dtype=np.intp)
        self._box_of_body[np.asarray(body_ids, dtype=np.intp)] = np.arange(self.num_boxes)
        if self.num_boxes:
            self._union_min = self.box_min_m.min(axis=0)
            self._union_max = self.box_max_m.max(axis=0)

    def close(self) -> None:
        """Disconnect the private pybullet client (idempotent)."""
        self._finalizer()

    def __enter__(self) -> PyBulletObstacleScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _cast(self, starts: np.ndarray, ends: np.ndarray, hit_number: int) -> np.ndarray:
        """Body id of the ``hit_number``-th hit of each ray (−1 for none), in chunks pybullet accepts."""
        if not self._finalizer.alive:
            raise RuntimeError("PyBulletObstacleScene is closed")
        out = np.empty(starts.shape[0], dtype=np.intp)
        batch = self.ray_batch_size
        for begin in range(0, starts.shape[0], batch):
            stop = min(begin + batch, starts.shape[0])
            results = self._p.rayTestBatch(
                np.ascontiguousarray(starts[begin:stop]),
                np.ascontiguousarray(ends[begin:stop]),
                numThreads=self.num_threads,
                reportHitNumber=hit_number,
                physicsClientId=self._client,
            )
            if len(results) != stop - begin:
                raise RuntimeError(f"pybullet returned {len(results)} ray results for {stop - begin} rays")
            out[begin:stop] = [r[0] for r in results]
        self.rays_cast += starts.shape[0]
        return out

    def crossings(self, starts_m: ArrayLike, ends_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Every (segment, box) pair where the segment crosses the box, sorted and unique."""
        a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
        if a.shape != b.shape:
            raise ValueError(f"starts_m and ends_m differ in shape: {a.shape} vs {b.shape}")
        if self.num_boxes == 0 or a.shape[0] == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        seg_parts: list[np.ndarray] = []
        box_parts: list[np.ndarray] = []
        # boxes that contain the start point: the ray from inside does not report them
        inside_seg, inside_box = np.nonzero(points_in_boxes(a, self.box_min_m, self.box_max_m))
        seg_parts.append(inside_seg)
        box_parts.append(inside_box)
        # broad phase: skip segments whose bounding box misses the union of all boxes, and points
        length_sq = np.einsum("ij,ij->i", b - a, b - a)
        candidates = np.flatnonzero(
            (length_sq > _DEGENERATE_LENGTH_M**2)
            & np.all(np.minimum(a, b) < self._union_max, axis=1)
            & np.all(np.maximum(a, b) > self._union_min, axis=1)
        )
        hit_number = 0
        while candidates.size and hit_number < self.num_boxes:
            bodies = self._cast(a[candidates], b[candidates], hit_number)
            hit = bodies >= 0
            candidates = candidates[hit]
            seg_parts.append(candidates)
            box_parts.append(self._box_of_body[bodies[hit]])
            hit_number += 1
        return _sorted_unique_pairs(seg_parts, box_parts, self.num_boxes)


def _disconnect(client: int) -> None:
    from swarm_env.pybullet_import import import_pybullet

    p = import_pybullet()

    with contextlib.suppress(p.error):  # already gone (e.g. at interpreter shutdown)
        p.disconnect(physicsClientId=client)


class PairLossCache:
    """(N, N) NLOS loss in dB between node pairs, re-cast only for pairs whose endpoints moved.

    Nodes in hold mode keep their position, so after the first update only the rows and columns of
    moving nodes cost ray casts; without boxes nothing is ever cast. A node counts as moved when it
    is more than ``tolerance_m`` (per axis) from where its pairs were last cast — by default 1 mm,
    the resolution of pybullet's collision margin, so that hover jitter of a flight simulation does
    not force re-casts; 0 re-casts on any change.
    """

    def __init__(self, scene: PyBulletObstacleScene, box_loss_db: np.ndarray, tolerance_m: float = 1e-3) -> None:
        if not tolerance_m >= 0.0:
            raise ValueError(f"tolerance_m must be >= 0; got {tolerance_m}")
        self.scene = scene
        self.box_loss_db = np.asarray(box_loss_db, dtype=np.float64)
        self.tolerance_m = float(tolerance_m)
        self._positions_m: np.ndarray | None = None
        self._loss_db: np.ndarray | None = None
        self._pairs: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, positions_m: np.ndarray) -> tuple[np.ndarray, bool]:
        """Return (loss matrix in dB, whether any value changed since the last call)."""
        pos = np.asarray(positions_m, dtype=np.float64)
        n = pos.shape[0]
        if self._positions_m is None or self._positions_m.shape != pos.shape:
            self._loss_db = np.zeros((n, n))
            self._pairs = np.triu_indices(n, k=1)
            self._positions_m = pos.copy()
            moved = np.ones(n, dtype=bool)
        else:
            moved = np.any(np.abs(pos - self._positions_m) > self.tolerance_m, axis=1)
            if not moved.any():
                return self._loss_db, False
            self._positions_m[moved] = pos[moved]
        rows, cols = self._pairs
        if not moved.all():
            redo = moved[rows] | moved[cols]
            rows, cols = rows[redo], cols[redo]
        seg, box = self.scene.crossings(pos[rows], pos[cols])
        pair_loss = np.bincount(seg, weights=self.box_loss_db[box], minlength=rows.shape[0])
        loss = self._loss_db
        changed = not np.array_equal(loss[rows, cols], pair_loss)
        loss[rows, cols] = pair_loss
        loss[cols, rows] = pair_loss
        return loss, changed or moved.all()
