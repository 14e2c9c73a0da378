"""A fluid MAC: collision-driven backoff of each radio's attempt rate.

Radios share the band without coordination. A radio that keeps transmitting while its packets
collide only makes things worse (a saturated ALOHA channel collapses), so, like binary exponential
backoff, each radio limits the fraction of the period it may transmit: halved after a period in which
most of its packets collided, raised additively after a good one. The collision measure is the node's
own: the goodput its links achieved over what they would achieve with no interferer on the air (0
for a radio whose links deliver nothing even alone: no attempt is acknowledged). A radio with a
backlog keeps attempting even when its link delivers nothing (the data plane's
``attempt_dead_links``), so its cap, never below ``BACKOFF_FLOOR``, is also how often it collides.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

BACKOFF_DECREASE = 0.5
BACKOFF_INCREASE = 0.1
BACKOFF_FLOOR = 0.05
COLLISION_THRESHOLD = 0.5  # success ratio below which a period counts as collided


def backoff_cap(cap: ArrayLike, success_ratio: ArrayLike, transmitted: ArrayLike) -> np.ndarray:
    """Next period's attempt cap per node: ×0.5 where a transmitting node's success ratio fell below
    0.5, +0.1 (up to 1) elsewhere; nodes that did not transmit recover additively."""
    c = np.asarray(cap, dtype=float)
    collided = np.asarray(transmitted, dtype=bool) & (np.asarray(success_ratio, dtype=float) < COLLISION_THRESHOLD)
    return np.where(collided, np.maximum(BACKOFF_FLOOR, BACKOFF_DECREASE * c), np.minimum(1.0, c + BACKOFF_INCREASE))
