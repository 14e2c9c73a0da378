"""`neighbor_slots` (one compiled pass per receiver, argpartition where the K-th strongest ties) against
the plain definition: the K strongest senders by ``np.argpartition`` over each receiver's whole row."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env.environment.observations import neighbor_slots


def reference_slots(gain: np.ndarray, k: int) -> np.ndarray:
    n = gain.shape[-1]
    received = np.swapaxes(gain, -1, -2).copy()  # [i, j]: gain from j to i
    received[..., np.arange(n), np.arange(n)] = -np.inf
    return np.sort(np.argpartition(-received, k - 1, axis=-1)[..., :k], axis=-1)


@pytest.mark.parametrize("seed", range(4))
def test_neighbor_slots_equal_argpartition_with_and_without_ties(seed):
    rng = np.random.default_rng(seed)
    for trial in range(60):
        n = int(rng.integers(4, 50)) if trial % 4 else int(rng.integers(64, 90))
        k = int(rng.integers(1, n - 1))
        lead = () if trial % 2 else (int(rng.integers(1, 4)),)
        gain = rng.random((*lead, n, n)).astype(np.float32)
        if trial % 3 == 0:
            gain = np.round(gain * 4).astype(np.float32) / 4  # many ties, at the K-th place too
        if trial % 5 == 0:
            gain[..., : n // 2] = 0.0  # receivers that hear nothing from half the nodes
        got = neighbor_slots(gain, k)
        assert got.shape == (*lead, n, k)
        np.testing.assert_array_equal(got, reference_slots(gain, k))


def test_every_other_node_gets_a_slot_when_there_are_enough():
    gain = np.random.default_rng(0).random((5, 5)).astype(np.float32)
    np.testing.assert_array_equal(neighbor_slots(gain, 4), [[1, 2, 3, 4], [0, 2, 3, 4], [0, 1, 3, 4],
                                                            [0, 1, 2, 4], [0, 1, 2, 3]])
