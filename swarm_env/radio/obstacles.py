"""Which axis-aligned boxes does the line of sight between two nodes cross?

A box counts for a segment when the segment passes through the box's *interior* with positive
length: grazing a face, an edge or a corner, or ending exactly on a face, does not count. Each
crossed box adds its own NLOS penalty once, however far the segment runs inside it.

Three implementations:

* :func:`segment_box_crossings_slab` — the textbook slab method in numpy, exact in floating point:
  the reference the tests hold the others to.
* :class:`SlabObstacleScene` (:func:`segment_box_crossings`, :meth:`SlabObstacleScene.pair_crossings`)
  — what the radio model uses: the same decisions as the reference, bit for bit (the same rounded
  operations on the same operands decide), but computed only for the segments whose bounding box
  reaches into a box, and, for the N(N−1)/2 node pairs of a swarm, from per-node tables so that
  the pairs every box rejects are never touched (the notes above :func:`segment_box_crossings`).
* :class:`PyBulletObstacleScene` — the same question as batched multi-hit ray tests in a private
  ``p.DIRECT`` client that holds only static box collision shapes (the flight simulation is a
  separate client); the radio model used it before the fast slab test. Facts of pybullet 3.2.x it
  relies on, checked against the installed build:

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

All return the crossings as a sparse list of ``(segment index, box index)`` pairs, sorted and
unique, so counts and per-box losses follow from ``np.bincount``. pybullet is imported only when a
pybullet scene is built, so the pure formulas of this package load without it.
"""

from __future__ import annotations

import contextlib
import weakref

import numpy as np
from numba import njit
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


# --------------------------------------------------------------------------- fast exact slab test
#
# The reference clips s(t) = a + t·d, d = b − a, against each slab lo < x < hi of each box. For a
# given box, sort every endpoint of every axis into L (x <= lo), M (lo < x < hi) or R (x >= hi):
#
# * both endpoints in L (or both in R) on some axis: the reference rejects the box (its t values on
#   that axis lie outside [0, 1] after rounding, by monotonicity of rounded subtraction and
#   division), so these pairs are never computed;
# * otherwise the entry bound on an axis is the start's slab face (lo for L, hi for R) and the exit
#   bound is the end's; an endpoint in M has no face there, and the formula below gives it t = 0
#   (start) or t = fl(d / d) = 1 (end), which is what the reference's max(0, ·) and min(1, ·) make
#   of its own (negative, resp. >= 1) values for that face. So with
#
#       B(p) = lo if p <= lo, hi if p >= hi, else p        (per endpoint, axis and box)
#       t_entry = fl(fl(B(a) − a) / d),   t_exit = fl(fl(B(b) − a) / d)
#
#   every t that decides is computed with the reference's own operations on the same operands
#   (fl(lo − a) / d or fl(hi − a) / d), and max(0, t_entry...) < min(1, t_exit...) is its decision.
#   An axis with d = 0 has both endpoints in M here (L–L and R–R are rejected): 0 / 0 gives NaN,
#   which fmax / fmin skip, as the reference's ±inf for a segment inside that slab.
#
# For node pairs the codes, B(p) and fl(B(a) − a) are per node, so they are computed once per box
# for all N nodes, and candidate pairs are enumerated region by region (27 code combinations per
# box) without touching the pairs every box rejects.

_LOW, _INSIDE, _HIGH = 0, 1, 2
_COMBOS_PER_CHUNK = 1 << 13  # combos per pass of the decision: its arrays stay in cache


# Node pairs are sorted by five codes per box: the three axes (exact, as above) and the two
# diagonals u = x + y and v = x − y of the horizontal plane, whose slabs are the box's supports
# lo_x + lo_y < u < hi_x + hi_y and lo_x − hi_y < v < hi_x − lo_y. A node is L (or R) on a diagonal
# only when it lies beyond the support by a margin μ = 1e-9·max(1, largest |coordinate|): a pair with
# both nodes beyond one support is then separated from the box by at least μ/√2 (up to rounding far
# below μ), which keeps the reference's clipped interval empty by a gap in t of μ/(√2·(1 + √3)·|d|₁)
# ≥ 1e-10, far above its rounding (< 1e-15). So the diagonals only reject pairs the reference
# rejects too; they cut the bounding-box candidates of a flat swarm about in half. The decision
# itself uses the axes only.
_DIRECTIONS = 5
_REGIONS = 3**_DIRECTIONS
_DIAGONAL_MARGIN = 1e-9
_REGION_CODES = np.stack([(np.arange(_REGIONS) // 3**k) % 3 for k in range(_DIRECTIONS)], axis=1)
_INSIDE_REGION = int(np.sum(3 ** np.arange(_DIRECTIONS)))  # every code inside


def _slab_codes(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per-axis L/M/R code (0/1/2) of points against one or several boxes (broadcasting)."""
    return (points > lo).astype(np.int8) + (points >= hi)


def _face_bounds(points: np.ndarray, codes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """B(p): the slab face an endpoint sees (lo for L, hi for R), the point itself inside."""
    return np.where(codes == _LOW, lo, np.where(codes == _HIGH, hi, points))


def _clip_decisions(starts: list[np.ndarray], entry_num: list[np.ndarray], exit_bound: list[np.ndarray],
                    ends: list[np.ndarray]) -> np.ndarray:
    """The reference decision max(0, t_entry…) < min(1, t_exit…) over the given axes (see above)."""
    t_enter = np.zeros(starts[0].shape[0])
    t_exit = np.ones(starts[0].shape[0])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for a, num, bound, b in zip(starts, entry_num, exit_bound, ends, strict=True):
            d = b - a
            np.fmax(t_enter, num / d, out=t_enter)
            np.fmin(t_exit, (bound - a) / d, out=t_exit)
    return t_enter < t_exit


def segment_box_crossings(
    starts_m: ArrayLike, ends_m: ArrayLike, box_min_m: ArrayLike, box_max_m: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The same crossings as :func:`segment_box_crossings_slab`, bit for bit, computed only for the
    segments whose bounding box reaches into each box (see the notes above this function)."""
    a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
    if a.shape != b.shape:
        raise ValueError(f"starts_m and ends_m differ in shape: {a.shape} vs {b.shape}")
    lo = np.asarray(box_min_m, dtype=np.float64).reshape(-1, 3)
    hi = np.asarray(box_max_m, dtype=np.float64).reshape(-1, 3)
    seg_parts: list[np.ndarray] = []
    box_parts: list[np.ndarray] = []
    for m in range(lo.shape[0]):
        code_a = _slab_codes(a, lo[m], hi[m])
        code_b = _slab_codes(b, lo[m], hi[m])
        cand = np.flatnonzero(~((code_a == code_b) & (code_a != _INSIDE)).any(axis=1))
        if not cand.size:
            continue
        ca, cb, sa, sb = code_a[cand], code_b[cand], a[cand], b[cand]
        axes = range(3)
        bound_a = _face_bounds(sa, ca, lo[m], hi[m])
        bound_b = _face_bounds(sb, cb, lo[m], hi[m])
        hit = _clip_decisions([sa[:, k] for k in axes], [bound_a[:, k] - sa[:, k] for k in axes],
                              [bound_b[:, k] for k in axes], [sb[:, k] for k in axes])
        seg_parts.append(cand[hit])
        box_parts.append(np.full(seg_parts[-1].shape, m, dtype=np.intp))
    return _sorted_unique_pairs(seg_parts, box_parts, max(lo.shape[0], 1))


class SlabObstacleScene:
    """Static boxes queried with the exact slab test: the same answers as
    :func:`segment_box_crossings_slab`, fast for the N(N−1)/2 node pairs of a swarm (see
    :meth:`pair_crossings`). Same interface as :class:`PyBulletObstacleScene` (``crossings``,
    ``close``, ``rays_cast``: here the number of segments tested), and needs no pybullet."""

    def __init__(self, box_min_m: ArrayLike, box_max_m: ArrayLike) -> None:
        self.box_min_m, self.box_max_m, _ = validate_boxes(box_min_m, box_max_m)
        self.num_boxes = self.box_min_m.shape[0]
        self.rays_cast = 0  # segments tested so far, for tests and benchmarks

    def close(self) -> None:
        """Nothing to release (kept for the interface of the pybullet scene)."""

    def __enter__(self) -> SlabObstacleScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def crossings(self, starts_m: ArrayLike, ends_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Every (segment, box) pair where the segment crosses the box, sorted and unique."""
        seg, box = segment_box_crossings(starts_m, ends_m, self.box_min_m, self.box_max_m)
        self.rays_cast += np.asarray(starts_m).reshape(-1, 3).shape[0]
        return seg, box

    def pair_crossings(
        self, positions_m: ArrayLike, moved: ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Crossings of the segments between node pairs i < j (from i to j, as the reference takes
        ``positions[rows]`` to ``positions[cols]`` of ``np.triu_indices``), only for pairs with a
        node in ``moved`` (default: all). Returns (i, j, box) arrays sorted by box; a pair appears
        once per box it crosses."""
        pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
        n = pos.shape[0]
        moved_mask = np.ones(n, dtype=bool) if moved is None else np.asarray(moved, dtype=bool).reshape(n)
        num_moved = int(np.count_nonzero(moved_mask))
        self.rays_cast += num_moved * (n - num_moved) + num_moved * (num_moved - 1) // 2
        empty = np.zeros(0, dtype=np.intp)
        if self.num_boxes == 0 or num_moved == 0 or n < 2:
            return empty, empty, empty
        i_parts, j_parts, box_parts = [], [], []
        for rows, cols, boxes in _pair_candidates_hits(pos, moved_mask, self.box_min_m, self.box_max_m):
            i_parts.append(rows)
            j_parts.append(cols)
            box_parts.append(boxes)
        if not i_parts:
            return empty, empty, empty
        rows, cols, boxes = np.concatenate(i_parts), np.concatenate(j_parts), np.concatenate(box_parts)
        order = np.argsort(boxes, kind="stable")
        return rows[order], cols[order], boxes[order]


def _pair_candidates_hits(pos: np.ndarray, moved: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Yield (i, j, box) hit arrays of the node pairs with a moved node, box group by box group."""
    n, num_boxes = pos.shape[0], lo.shape[0]
    codes = _slab_codes(pos[None, :, :], lo[:, None, :], hi[:, None, :])  # (M, N, 3)
    bounds = _face_bounds(pos[None, :, :], codes, lo[:, None, :], hi[:, None, :])  # (M, N, 3)
    entry_num = bounds - pos[None, :, :]  # fl(B(a) − a): 0 inside
    # tables indexed by flat id m·N + node
    pos_flat = [np.tile(pos[:, k], num_boxes) for k in range(3)]
    entry_flat = [entry_num[:, :, k].ravel() for k in range(3)]
    bound_flat = [bounds[:, :, k].ravel() for k in range(3)]
    margin = _DIAGONAL_MARGIN * max(1.0, float(np.max(np.abs(pos), initial=0.0)),
                                    float(np.max(np.abs(lo))), float(np.max(np.abs(hi))))
    u, v = pos[:, 0] + pos[:, 1], pos[:, 0] - pos[:, 1]
    region = codes[:, :, 0] + 3 * codes[:, :, 1] + 9 * codes[:, :, 2]
    for k, (coord, low, high) in enumerate(((u, lo[:, 0] + lo[:, 1], hi[:, 0] + hi[:, 1]),
                                            (v, lo[:, 0] - hi[:, 1], hi[:, 0] - lo[:, 1])), start=3):
        diagonal = (coord[None, :] > (low - margin)[:, None]).astype(np.int64)
        diagonal += coord[None, :] >= (high + margin)[:, None]
        region = region + 3**k * diagonal
    # within a box, nodes sorted by region, moved ones first in each region, by index within
    key = 2 * region + (~moved)[None, :]
    order = np.argsort(key, axis=1, kind="stable")
    order_flat = (order + (np.arange(num_boxes) * n)[:, None]).ravel()
    counts = np.bincount((key + 2 * _REGIONS * np.arange(num_boxes)[:, None]).ravel(),
                         minlength=2 * _REGIONS * num_boxes).reshape(num_boxes, 2 * _REGIONS)
    offsets = np.cumsum(counts, axis=1) - counts + (np.arange(num_boxes) * n)[:, None]
    # an axis no node leaves (every code inside) never decides for that box
    box_axes = (codes != _INSIDE).any(axis=1)  # (M, 3)
    # the pairs (g <= h) of each box's occupied regions that no direction rejects
    occupied = (counts[:, 0::2] + counts[:, 1::2]) > 0  # (M, regions)
    width = int(occupied.sum(axis=1).max())
    ranked = np.argsort(~occupied, axis=1, kind="stable")[:, :width]  # occupied regions first
    present = np.take_along_axis(occupied, ranked, axis=1)
    a, b = np.triu_indices(width)
    boxes = np.repeat(np.arange(num_boxes), a.size)
    gg, hh = ranked[:, a].ravel(), ranked[:, b].ravel()
    ok = (present[:, a] & present[:, b]).ravel()
    cg, ch = _REGION_CODES[gg], _REGION_CODES[hh]
    ok &= ~((cg == ch) & (cg != _INSIDE)).any(axis=1)
    boxes, gg, hh, cg, ch = boxes[ok], gg[ok], hh[ok], cg[ok], ch[ok]
    axes = ~((cg[:, :3] == _INSIDE) & (ch[:, :3] == _INSIDE)) & box_axes[boxes]
    # sub-blocks (rows × columns of the region-sorted order) that hold every candidate pair once:
    # g < h: moved(g) × all(h) and static(g) × moved(h); g = h (inside the box): moved × static,
    # and moved × moved (upper triangle, below)
    c_mov_g, c_sta_g = counts[boxes, 2 * gg], counts[boxes, 2 * gg + 1]
    c_mov_h, c_sta_h = counts[boxes, 2 * hh], counts[boxes, 2 * hh + 1]
    o_mov_g, o_mov_h = offsets[boxes, 2 * gg], offsets[boxes, 2 * hh]
    distinct = gg != hh
    row_start = np.concatenate([o_mov_g, o_mov_g + c_mov_g])
    row_count = np.concatenate([c_mov_g, c_sta_g])
    col_start = np.concatenate([np.where(distinct, o_mov_h, o_mov_h + c_mov_h), o_mov_h])
    col_count = np.concatenate([np.where(distinct, c_mov_h + c_sta_h, c_sta_h), c_mov_h * distinct])
    sub_axes = np.concatenate([axes, axes])
    live = (row_count * col_count) > 0
    # moved × moved inside a box: the upper triangle of each box's inside group
    inside = np.flatnonzero(counts[:, 2 * _INSIDE_REGION] >= 2)
    tri_i, tri_j = [], []
    for m in inside.tolist():
        start, count = offsets[m, 2 * _INSIDE_REGION], counts[m, 2 * _INSIDE_REGION]
        p, q = np.triu_indices(int(count), k=1)
        tri_i.append(order_flat[start + p])
        tri_j.append(order_flat[start + q])
    if tri_i:
        ti, tj = np.concatenate(tri_i), np.concatenate(tri_j)
        yield _decide(np.minimum(ti, tj), np.maximum(ti, tj), np.ones(3, dtype=bool), pos_flat, entry_flat,
                      bound_flat, n)
    # one pass per set of deciding axes (typically one or two sets), chunked by rows
    if not live.any():
        return
    axis_sets, axis_set_of = np.unique(sub_axes[live], axis=0, return_inverse=True)
    live_idx = np.flatnonzero(live)
    for set_id, axis_set in enumerate(axis_sets):
        idx = live_idx[axis_set_of.reshape(-1) == set_id]
        yield from _enumerate_and_decide(row_start[idx], row_count[idx], col_start[idx], col_count[idx],
                                         axis_set, order_flat, pos_flat, entry_flat, bound_flat, n)


def _enumerate_and_decide(row_start, row_count, col_start, col_count, axis_set, order_flat, pos_flat,
                          entry_flat, bound_flat, n):
    # one entry per row of every sub-block: its node and its columns
    row_sub = np.repeat(np.arange(row_start.size), row_count)
    first_row = np.cumsum(row_count) - row_count
    row_node = order_flat[row_start[row_sub] + np.arange(row_sub.size) - first_row[row_sub]]
    row_cols = col_count[row_sub]
    row_col_start = col_start[row_sub]
    combos_before = np.concatenate([[0], np.cumsum(row_cols)])
    begin = 0
    while begin < row_sub.size:
        stop = int(np.searchsorted(combos_before, combos_before[begin] + _COMBOS_PER_CHUNK, side="right")) - 1
        stop = min(max(stop, begin + 1), row_sub.size)
        cols = row_cols[begin:stop]
        first = combos_before[begin:stop] - combos_before[begin]
        total = int(combos_before[stop] - combos_before[begin])
        node_i = np.repeat(row_node[begin:stop], cols)
        node_j = order_flat[np.repeat(row_col_start[begin:stop] - first, cols) + np.arange(total)]
        yield _decide(np.minimum(node_i, node_j), np.maximum(node_i, node_j), axis_set, pos_flat, entry_flat,
                      bound_flat, n)
        begin = stop


def _decide(s, e, axis_set, pos_flat, entry_flat, bound_flat, n):
    """(i, j, box) of the candidate pairs (flat ids m·N + node, start s < end e) that cross."""
    axes = np.flatnonzero(axis_set).tolist()
    if axes:
        hit = np.flatnonzero(_clip_decisions([pos_flat[k][s] for k in axes], [entry_flat[k][s] for k in axes],
                                             [bound_flat[k][e] for k in axes], [pos_flat[k][e] for k in axes]))
        s, e = s[hit], e[hit]
    # else both endpoints lie inside the box on every axis: all cross
    box = s // n
    return s - box * n, e - box * n, box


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


@njit(cache=True)
def _add_box_losses(loss, rows, cols, boxes, box_loss_db):
    """``loss[i, j]`` and ``loss[j, i]`` += the loss of each crossed box, crossings listed by box."""
    for c in range(rows.size):
        value = box_loss_db[boxes[c]]
        loss[rows[c], cols[c]] += value
        loss[cols[c], rows[c]] += value


class PairLossCache:
    """(N, N) NLOS loss in dB between node pairs, re-cast only for pairs whose endpoints moved.

    Nodes in hold mode keep their position, so after the first update only the rows and columns of
    moving nodes are cast; without boxes nothing is ever cast. A node counts as moved when it is more
    than ``tolerance_m`` (per axis) from where its pairs were last cast — by default 1 mm, so that
    hover jitter of a flight simulation does not force re-casts; 0 re-casts on any change.

    ``scene`` is a :class:`SlabObstacleScene` (exact; what the radio model uses) or a
    :class:`PyBulletObstacleScene`. Each pair's loss is the sum of its crossed boxes' losses, added
    in box order.
    """

    def __init__(self, scene: SlabObstacleScene | PyBulletObstacleScene, box_loss_db: np.ndarray,
                 tolerance_m: float = 1e-3) -> None:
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
            self._pairs = None
            self._positions_m = pos.copy()
            moved = np.ones(n, dtype=bool)
        else:
            moved = np.any(np.abs(pos - self._positions_m) > self.tolerance_m, axis=1)
            if not moved.any():
                return self._loss_db, False
            self._positions_m[moved] = pos[moved]
        if not isinstance(self.scene, SlabObstacleScene):
            return self._update_by_segments(pos, moved)
        every = bool(moved.all())
        rows, cols, boxes = self.scene.pair_crossings(pos, None if every else moved)
        loss = self._loss_db
        before = None if every else loss[moved]
        if every:
            loss.fill(0.0)
        else:
            loss[moved, :] = 0.0
            loss[:, moved] = 0.0
        # boxes come sorted, and a pair crosses a box at most once: each pair's losses add in box order
        _add_box_losses(loss, np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64),
                        np.asarray(boxes, dtype=np.int64), self.box_loss_db)
        return loss, every or not np.array_equal(before, loss[moved])

    def _update_by_segments(self, pos: np.ndarray, moved: np.ndarray) -> tuple[np.ndarray, bool]:
        """The same for a scene that only answers ``crossings(starts, ends)`` (pybullet's)."""
        n = pos.shape[0]
        if self._pairs is None:
            self._pairs = np.triu_indices(n, k=1)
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
