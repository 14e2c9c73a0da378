"""The sub-band plan for B worlds: `swarm_env.network.channels.scenario_sub_bands`, world by world,
behind one cache keyed by a world's route table and band requests.

Why a cache and not array code: the plan is a greedy pass in a fixed visiting order, where each
transmitter's choice depends on the bands already placed, so it does not vectorize without changing
its decisions. Routes change far less often than periods, and worlds of one scenario often hold the
same table (every world starts on the min-hop routes), so most lookups hit; a world whose table and
requests are the last call's keeps its plan without a lookup. Each value is the
single function's own result, so the batched world and the single env agree by construction.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.batched.worlds import check_num_worlds
from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.network.channels import scenario_sub_bands
from swarm_env.scenario import Scenario


class BatchedSubBands:
    """(B, N) sub-bands of B worlds of ``scenario``; see the module docstring.

    ``max_entries``: how many distinct (routes, requests) plans are kept (least recently used out).
    """

    def __init__(self, scenario: Scenario, num_worlds: int, max_entries: int = 65_536) -> None:
        if isinstance(max_entries, bool) or not isinstance(max_entries, int) or max_entries < 1:
            raise field_error("max_entries", max_entries, "an integer >= 1", SwarmEnvError)
        self.scenario = scenario
        self.num_worlds = check_num_worlds(num_worlds)
        self.max_entries = max_entries
        self._cache: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self.hits = 0
        self.misses = 0
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # last call's keys and plans

    def __call__(self, next_hop: ArrayLike, requested: ArrayLike | None = None,
                 hop_index: ArrayLike | None = None) -> np.ndarray:
        """Every world's plan for its routes (B, S, N) and band requests (B, N; −1 = the rule decides)."""
        n = self.scenario.num_nodes
        s_count = len(self.scenario.sessions)
        shape = (self.num_worlds, s_count, n)
        table = np.asarray(next_hop, dtype=np.int64)
        if table.shape != shape:
            raise field_error("next_hop.shape", table.shape, f"{shape} = (worlds, sessions, nodes)", ActionError)
        wish = None if requested is None else np.asarray(requested, dtype=np.int64)
        if wish is not None and wish.shape != shape[::2]:
            raise field_error("sub_band.shape", wish.shape, f"{shape[::2]} = (worlds, nodes)", ActionError)
        hops = None if hop_index is None else np.asarray(hop_index, dtype=np.int64)
        # a world whose (routes, requests) are last call's keeps its plan; the others look theirs up
        keys = table.reshape(self.num_worlds, -1)
        if wish is not None:
            keys = np.concatenate([keys, wish], axis=1)
        last = self._last
        if last is None or last[0].shape != keys.shape:
            changed = np.arange(self.num_worlds)
            out = np.empty((self.num_worlds, n), dtype=np.int64)
        else:
            changed = np.flatnonzero((keys != last[0]).any(axis=1))
            out = last[1].copy()
            self.hits += self.num_worlds - changed.size
        for k in changed.tolist():
            out[k] = self._plan(table[k], None if wish is None else wish[k], None if hops is None else hops[k])
        self._last = (keys.copy(), out.copy())
        return out

    def _plan(self, table: np.ndarray, wish: np.ndarray | None, hops: np.ndarray | None) -> np.ndarray:
        key = table.tobytes() + (b"" if wish is None else wish.tobytes())
        band = self._cache.get(key)
        if band is None:
            self.misses += 1
            band = np.asarray(scenario_sub_bands(self.scenario, table, wish, hop_index=hops), dtype=np.int64)
            band.setflags(write=False)
            self._cache[key] = band
            if len(self._cache) > self.max_entries:
                self._cache.popitem(last=False)
        else:
            self.hits += 1
            self._cache.move_to_end(key)
        return band
