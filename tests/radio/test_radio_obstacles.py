"""Line-of-sight obstacle crossings: pybullet rays and the numpy slab method vs hand counts."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.errors import ScenarioError
from swarm_env.radio import (
    ChannelParams,
    PyBulletObstacleScene,
    RadioModel,
    SlabObstacleScene,
    path_loss_db,
    segment_box_crossings,
    segment_box_crossings_slab,
    validate_boxes,
)

# one box x ∈ [4, 6], y ∈ [−1, 1], z ∈ [−1, 1]
BOX_MIN = np.array([[4.0, -1.0, -1.0]])
BOX_MAX = np.array([[6.0, 1.0, 1.0]])

# (start, end, boxes crossed by hand)
SINGLE_BOX_CASES = [
    ((0, 0, 0), (10, 0, 0), 1),  # straight through the middle
    ((10, 0, 0), (0, 0, 0), 1),  # the same, reversed
    ((0, 2, 0), (10, 2, 0), 0),  # passes 1 m beside it
    ((0, 1, 0), (10, 1, 0), 0),  # grazes the face y = 1: no interior crossed
    ((0, 0, 0), (4, 0, 0), 0),  # ends exactly on the face x = 4
    ((0, 0, 0), (3.99, 0, 0), 0),  # stops 1 cm short
    ((0, 0, 0), (4.01, 0, 0), 1),  # enters by 1 cm
    ((0, 0, 0), (5, 0, 0), 1),  # ends inside
    ((5, 0, 0), (10, 0, 0), 1),  # starts inside
    ((4.5, 0, 0), (5.5, 0.5, 0.5), 1),  # both ends inside: still one box
    ((5, 0, 0), (5, 0, 0), 1),  # a point inside
    ((3, 0, 0), (5, 2, 2), 0),  # touches the corner (4, 1, 1) only
    ((3, -0.01, 0), (5, 1.99, 0), 1),  # cuts the edge x = 4, y = 1 by 1 cm
    ((6, 0, 0), (10, 0, 0), 0),  # starts on the far face, leaves
    ((5, -5, 0), (5, 5, 0), 1),  # crosses along y
    ((5, 0, -5), (5, 0, 5), 1),  # crosses along z
]


def _counts(crossings: tuple[np.ndarray, np.ndarray], num_segments: int) -> np.ndarray:
    return np.bincount(crossings[0], minlength=num_segments)


@pytest.fixture(scope="module")
def one_box_scene():
    scene = PyBulletObstacleScene(BOX_MIN, BOX_MAX)
    yield scene
    scene.close()


def test_single_box_hand_counts_both_implementations(one_box_scene: PyBulletObstacleScene) -> None:
    starts = np.array([c[0] for c in SINGLE_BOX_CASES], dtype=float)
    ends = np.array([c[1] for c in SINGLE_BOX_CASES], dtype=float)
    expected = np.array([c[2] for c in SINGLE_BOX_CASES])
    np.testing.assert_array_equal(_counts(segment_box_crossings_slab(starts, ends, BOX_MIN, BOX_MAX), 16), expected)
    np.testing.assert_array_equal(_counts(one_box_scene.crossings(starts, ends), 16), expected)


def test_single_box_hand_counts_fast_slab() -> None:
    starts = np.array([c[0] for c in SINGLE_BOX_CASES], dtype=float)
    ends = np.array([c[1] for c in SINGLE_BOX_CASES], dtype=float)
    expected = np.array([c[2] for c in SINGLE_BOX_CASES])
    np.testing.assert_array_equal(_counts(segment_box_crossings(starts, ends, BOX_MIN, BOX_MAX), 16), expected)


def _grazing_segments(rng: np.random.Generator, count: int, lo: np.ndarray, hi: np.ndarray) -> tuple:
    """Random segments, a third of them built to touch faces, edges and corners exactly."""
    starts = rng.uniform(-5.0, 35.0, (count, 3))
    ends = rng.uniform(-5.0, 35.0, (count, 3))
    k = count // 10
    ends[:k] = starts[:k]  # points, some of them inside boxes
    ends[k:2 * k] = starts[k:2 * k] + rng.normal(0.0, 0.3, (k, 3))  # short segments
    # endpoints on a 0.5 m lattice, the boxes' lattice: exact face, edge and corner contacts
    starts[2 * k:4 * k] = rng.integers(-2, 70, (2 * k, 3)) * 0.5
    ends[2 * k:4 * k] = rng.integers(-2, 70, (2 * k, 3)) * 0.5
    # one coordinate pinned to a face of a random box (segments in a face's plane, or ending on it)
    boxes = rng.integers(0, lo.shape[0], k)
    axis = rng.integers(0, 3, k)
    face = np.where(rng.random(k) < 0.5, lo[boxes, axis], hi[boxes, axis])
    rows = np.arange(4 * k, 5 * k)
    starts[rows, axis] = face
    ends[rows[: k // 2], axis[: k // 2]] = face[: k // 2]
    # endpoints one ulp either side of a face
    rows = np.arange(5 * k, 6 * k)
    starts[rows, axis] = np.nextafter(face, np.where(rng.random(k) < 0.5, np.inf, -np.inf))
    ends[rows, axis] = np.nextafter(face, np.where(rng.random(k) < 0.5, np.inf, -np.inf))
    return starts, ends


def test_fast_slab_equals_reference_on_10000_segments() -> None:
    rng = np.random.default_rng(11)
    centres = rng.integers(0, 60, (20, 3)) * 0.5
    half = rng.integers(2, 16, (20, 3)) * 0.5
    lo, hi = centres - half, centres + half
    starts, ends = _grazing_segments(rng, 10_000, lo, hi)
    with np.errstate(over="ignore"):  # a subnormal direction (ulps beside the face 0) sends t to ±inf
        reference = segment_box_crossings_slab(starts, ends, lo, hi)
        grown = set(zip(*segment_box_crossings_slab(starts, ends, lo - 1e-9, hi + 1e-9), strict=True))
        shrunk = set(zip(*segment_box_crossings_slab(starts, ends, lo + 1e-9, hi - 1e-9), strict=True))
    fast = segment_box_crossings(starts, ends, lo, hi)
    assert reference[0].size > 5_000  # many crossings, several per segment
    assert len(grown - shrunk) > 500  # and many exact contacts with faces, edges and corners
    np.testing.assert_array_equal(fast[0], reference[0])
    np.testing.assert_array_equal(fast[1], reference[1])
    with SlabObstacleScene(lo, hi) as scene:
        seg, box = scene.crossings(starts, ends)
        assert scene.rays_cast == 10_000
    np.testing.assert_array_equal(seg, reference[0])
    np.testing.assert_array_equal(box, reference[1])


@pytest.mark.parametrize("seed", range(12))
def test_pair_crossings_equal_reference(seed: int) -> None:
    # node pairs i < j cast from i to j (the reference's orientation), all pairs or those with a
    # moved node; lattice coordinates put nodes on faces, edges and corners, and inside boxes
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 80)), int(rng.integers(1, 10))
    pos = rng.integers(0, 12, (n, 3)) * 0.5 if seed % 2 else rng.uniform(0.0, 6.0, (n, 3))
    centres, half = rng.integers(0, 12, (m, 3)) * 0.5, rng.integers(1, 6, (m, 3)) * 0.5
    lo, hi = centres - half, centres + half
    moved = None if seed % 3 == 0 else rng.random(n) < 0.3
    rows, cols = np.triu_indices(n, k=1)
    if moved is not None:
        keep = moved[rows] | moved[cols]
        rows, cols = rows[keep], cols[keep]
    seg, box = segment_box_crossings_slab(pos[rows], pos[cols], lo, hi)
    expected = sorted(zip(rows[seg].tolist(), cols[seg].tolist(), box.tolist(), strict=True))
    with SlabObstacleScene(lo, hi) as scene:
        i, j, b = scene.pair_crossings(pos, moved)
        assert scene.rays_cast == rows.size
    assert np.all(np.diff(b) >= 0)  # sorted by box
    assert sorted(zip(i.tolist(), j.tolist(), b.tolist(), strict=True)) == expected


def test_pair_crossings_of_a_large_swarm_equal_reference() -> None:
    rng = np.random.default_rng(5)
    pos = np.column_stack([rng.uniform(0.0, 100.0, (300, 2)), rng.uniform(8.0, 12.0, 300)])
    centres = np.column_stack([rng.uniform(0.0, 100.0, (20, 2)), rng.uniform(4.0, 16.0, 20)])
    half = rng.uniform(1.0, 8.0, (20, 3))
    lo, hi = centres - half, centres + half
    rows, cols = np.triu_indices(300, k=1)
    seg, box = segment_box_crossings_slab(pos[rows], pos[cols], lo, hi)
    i, j, b = SlabObstacleScene(lo, hi).pair_crossings(pos)
    assert len(i) == len(seg) > 1000
    assert set(zip(i.tolist(), j.tolist(), b.tolist(), strict=True)) == set(
        zip(rows[seg].tolist(), cols[seg].tolist(), box.tolist(), strict=True))


def test_edge_contact_is_exact_in_the_slab_reference() -> None:
    # passes exactly through the edge x = 4, y = 1: zero-length contact. The slab method says 0;
    # pybullet's 1 mm collision margin may count it (documented tolerance), so only the slab is held.
    crossings = segment_box_crossings_slab(np.array([[3.0, 0, 0]]), np.array([[5.0, 2, 0]]), BOX_MIN, BOX_MAX)
    assert crossings[0].size == 0


def test_several_boxes_on_one_segment() -> None:
    # three unit boxes on the x axis at 2, 4 and 6, and one off to the side
    centres = np.array([[2.0, 0, 0], [4.0, 0, 0], [6.0, 0, 0], [4.0, 5.0, 0]])
    lo, hi = centres - 0.5, centres + 0.5
    starts = np.array([[0.0, 0, 0], [0.0, 0, 0], [3.0, 0, 0], [0.0, 5.0, 0], [2.0, 0, 0]])
    ends = np.array([[10.0, 0, 0], [4.2, 0, 0], [10.0, 0, 0], [10.0, 0, 0], [6.0, 0, 0]])
    # by hand: (0,0,0)→(10,0,0) all three axis boxes; →(4.2,0,0) the first two (ends inside the
    # second); (3,0,0)→ the last two; (0,5,0)→(10,0,0) runs along y = 5 − x/2, which is 2.75…3.25
    # over the side box's x-range (it needs y ≥ 4.5) and reaches |y| ≤ 0.5 only at x ≥ 9, past the
    # axis boxes: none; centre (2,0,0) → centre (6,0,0): all three (both ends inside a box)
    expected = [3, 2, 2, 0, 3]
    with PyBulletObstacleScene(lo, hi) as scene:
        pb_seg, pb_box = scene.crossings(starts, ends)
    sl_seg, sl_box = segment_box_crossings_slab(starts, ends, lo, hi)
    np.testing.assert_array_equal(np.bincount(sl_seg, minlength=5), expected)
    np.testing.assert_array_equal(np.bincount(pb_seg, minlength=5), expected)
    # and they agree on *which* boxes
    np.testing.assert_array_equal(pb_seg, sl_seg)
    np.testing.assert_array_equal(pb_box, sl_box)
    np.testing.assert_array_equal(sl_box[sl_seg == 1], [0, 1])


def test_random_segments_pybullet_equals_slab() -> None:
    rng = np.random.default_rng(7)
    centres = rng.uniform(0.0, 30.0, (15, 3))
    half = rng.uniform(0.2, 4.0, (15, 3))
    lo, hi = centres - half, centres + half
    starts = rng.uniform(-5.0, 35.0, (4000, 3))
    ends = rng.uniform(-5.0, 35.0, (4000, 3))
    ends[:200] = starts[:200]  # some points
    ends[200:400] = starts[200:400] + rng.normal(0.0, 0.5, (200, 3))  # some short segments
    sl = set(zip(*segment_box_crossings_slab(starts, ends, lo, hi), strict=True))
    with PyBulletObstacleScene(lo, hi) as scene:
        pb = set(zip(*scene.crossings(starts, ends), strict=True))
    # ignore decisions within 5 mm of a box surface (pybullet's collision margin is 1 mm)
    grown = set(zip(*segment_box_crossings_slab(starts, ends, lo - 5e-3, hi + 5e-3), strict=True))
    shrunk = set(zip(*segment_box_crossings_slab(starts, ends, lo + 5e-3, hi - 5e-3), strict=True))
    ambiguous = grown - shrunk
    assert len(sl) > 1000  # the sample does exercise crossings, several per segment
    assert (pb ^ sl) <= ambiguous
    assert len(ambiguous) < 0.05 * len(sl)


def test_batches_larger_than_pybullet_limit() -> None:
    # 40 000 rays through one box: more than two MAX_RAY_INTERSECTION_BATCH_SIZE batches
    n = 40_000
    y = np.linspace(-2.0, 2.0, n)
    starts = np.stack([np.zeros(n), y, np.zeros(n)], axis=1)
    ends = np.stack([np.full(n, 10.0), y, np.zeros(n)], axis=1)
    with PyBulletObstacleScene(BOX_MIN, BOX_MAX) as scene:
        seg, _ = scene.crossings(starts, ends)
        assert scene.ray_batch_size < n / 2
    inside = np.flatnonzero(np.abs(y) < 1.0 - 1e-3)
    assert set(inside.tolist()) <= set(seg.tolist())
    assert set(seg.tolist()) <= set(np.flatnonzero(np.abs(y) < 1.0 + 1e-3).tolist())


def test_model_applies_each_box_penalty_once() -> None:
    params = ChannelParams(obstacle_loss_db=10.0)
    # two boxes on the 0→1 line: one states 12 dB, the other (NaN) takes the default 10 dB
    lo = np.array([[2.0, -1.0, -1.0], [6.0, -1.0, -1.0]])
    hi = np.array([[3.0, 1.0, 1.0], [8.0, 1.0, 1.0]])
    with RadioModel(params, lo, hi, np.array([12.0, np.nan])) as model:
        model.reset(3, np.random.default_rng(0))
        positions = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
        gain = model.gain(positions)
    # 0↔1: 10 m through both boxes: 60.05 + 12 + 10 = 82.05 dB (the 2 m-thick box counts once)
    assert -10 * np.log10(gain[0, 1]) == pytest.approx(path_loss_db(10.0, params) + 22.0, abs=1e-4)
    assert gain[1, 0] == gain[0, 1]
    # 0↔2 is clear: 60.05 dB; 1↔2 (diagonal, y = 10 − x) passes y ∈ [−1, 1] only at x ≥ 9: clear
    assert -10 * np.log10(gain[0, 2]) == pytest.approx(path_loss_db(10.0, params), abs=1e-4)
    assert -10 * np.log10(gain[1, 2]) == pytest.approx(path_loss_db(np.sqrt(200.0), params), abs=1e-4)


def _nlos_db_by_slab(positions: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Reference NLOS loss (10 dB per box) for every pair, from the numpy slab method."""
    n = positions.shape[0]
    rows, cols = np.triu_indices(n, k=1)
    seg, _ = segment_box_crossings_slab(positions[rows], positions[cols], lo, hi)
    loss = np.zeros((n, n))
    per_pair = 10.0 * np.bincount(seg, minlength=rows.size)
    loss[rows, cols] = per_pair
    loss[cols, rows] = per_pair
    return loss


def _nlos_db_in_gain(gain: np.ndarray, positions: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    los_db = path_loss_db(d, ChannelParams())
    with np.errstate(divide="ignore"):
        return -10 * np.log10(gain) - los_db


def test_static_pairs_are_not_recast() -> None:
    rng = np.random.default_rng(3)
    lo = np.array([[10.0, 10.0, 0.0], [30.0, 0.0, 0.0]])
    hi = np.array([[20.0, 20.0, 5.0], [32.0, 40.0, 5.0]])
    n = 30
    positions = np.column_stack([rng.uniform(0.0, 40.0, (n, 2)), rng.uniform(0.5, 4.5, n)])
    power = np.full(n, 1e-3)
    on = np.ones(n, dtype=bool)
    chan = np.zeros(n, dtype=int)
    off_diagonal = ~np.eye(n, dtype=bool)
    with RadioModel(ChannelParams(), lo, hi, np.full(2, np.nan)) as model:
        model.reset(n, rng)
        first = model.evaluate(positions, power, on, chan)
        np.testing.assert_allclose(
            _nlos_db_in_gain(first.gain, positions)[off_diagonal],
            _nlos_db_by_slab(positions, lo, hi)[off_diagonal],
            atol=1e-3,
        )
        cast_first = model.rays_cast
        assert cast_first > 0
        model.evaluate(positions, 2 * power, on, chan)
        assert model.rays_cast == cast_first  # nothing moved: nothing cast
        jitter = positions + rng.uniform(-1e-4, 1e-4, positions.shape)
        model.evaluate(jitter, power, on, chan)
        assert model.rays_cast == cast_first  # hover jitter below the 1 mm tolerance: nothing cast
        moved = positions.copy()
        moved[4] += [0.5, 0.0, 0.0]
        second = model.evaluate(moved, power, on, chan)
        # only the n − 1 pairs of node 4, each cast at most (boxes + 1) times
        assert 0 < model.rays_cast - cast_first <= 3 * (n - 1)
    # pairs without node 4 kept their gain exactly, and the new pairs match the reference
    keep = np.arange(n) != 4
    np.testing.assert_array_equal(first.gain[np.ix_(keep, keep)], second.gain[np.ix_(keep, keep)])
    np.testing.assert_allclose(
        _nlos_db_in_gain(second.gain, moved)[off_diagonal],
        _nlos_db_by_slab(moved, lo, hi)[off_diagonal],
        atol=1e-3,
    )


def test_no_obstacles_cast_nothing() -> None:
    with RadioModel(ChannelParams(), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)) as model:
        model.reset(5, np.random.default_rng(0))
        model.gain(np.random.default_rng(1).uniform(0, 10, (5, 3)))
        assert model.rays_cast == 0


def test_bad_boxes_are_rejected_with_the_field_name() -> None:
    with pytest.raises(ScenarioError, match=r"obstacles_max_m\[1\]"):
        validate_boxes([[0, 0, 0], [1, 1, 1]], [[1, 1, 1], [2, 0.5, 2]])
    with pytest.raises(ScenarioError, match=r"obstacles_min_m\[0\]"):
        validate_boxes([[np.nan, 0, 0]], [[1, 1, 1]])
    with pytest.raises(ScenarioError, match="obstacle_loss_db"):
        validate_boxes([[0, 0, 0]], [[1, 1, 1]], [1.0, 2.0])
    with pytest.raises(ScenarioError, match="obstacles_min_m"):
        RadioModel(ChannelParams(), np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2))
