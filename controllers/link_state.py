"""A link-state table flooded in the node messages: every node's measured in-gains, per epoch.

SwarmControl's cross-layer planner (`controllers.cross_layer_plan`) needs the gain of every pair,
which no single node measures. As in OSPF's link-state flooding, each node measures the gains from
the neighbours it hears (pilot reciprocity: the observation's neighbour slots), averages them in dB
over one planning epoch, and broadcasts the table it knows: its own row and every row it has heard,
each tagged with the epoch it was measured in. A node keeps the rows of its two newest epochs.
Rows of one epoch never change once measured, so after a few periods (the network's diameter) every
node holds the same table for an epoch, and every node's plan of that epoch is the same.

Wire format (appended after the program's message and route trailer, ``block_size(N)`` floats):
N epoch tags (−1: row not held), then N rows — the rows of the sender's newest epoch — each the
owner's position (3 floats, m) and the N gains it measured, in dB (``NO_GAIN_DB`` where it does not
hear that transmitter).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

NO_GAIN_DB = -400.0  # "not heard" on the wire: far below any real gain
UNHEARD_DB = -300.0  # decoded gains at or below this are treated as not heard


ROW_POSITION = 3  # a row starts with its owner's position (m) at the close of the epoch


def block_size(num_nodes: int) -> int:
    """Floats the link-state block takes in one message: N epoch tags + N rows of 3 + N."""
    return num_nodes + num_nodes * (ROW_POSITION + num_nodes)


class LinkStateTable:
    """One node's view of every node's measured in-gains, for the newest epochs (module docstring)."""

    def __init__(self, num_nodes: int, me: int, keep_epochs: int = 2) -> None:
        self.n = int(num_nodes)
        self.me = int(me)
        self.keep_epochs = int(keep_epochs)
        # epoch -> node -> its row: position (m), then the gain from each transmitter (dB, NO_GAIN_DB unheard)
        self.rows: dict[int, dict[int, np.ndarray]] = {}
        self._sum_db = np.zeros(self.n)
        self._count = np.zeros(self.n)

    def measure(self, gain_w: Mapping[int, float]) -> None:
        """Add this period's own measurement (transmitter j -> measured linear gain j → me)."""
        for j, g in gain_w.items():
            if 0 <= int(j) < self.n and int(j) != self.me and np.isfinite(g) and g > 0.0:
                self._sum_db[int(j)] += 10.0 * float(np.log10(g))
                self._count[int(j)] += 1.0

    def close_epoch(self, epoch: int, position_m: np.ndarray) -> None:
        """Freeze the own row of ``epoch``: the node's position and the mean (dB) of the gains measured
        since the last close."""
        heard = self._count > 0
        gains = np.full(self.n, NO_GAIN_DB)
        gains[heard] = self._sum_db[heard] / self._count[heard]
        row = np.concatenate([np.asarray(position_m, dtype=float).reshape(ROW_POSITION), gains])
        # kept at the wire's precision, so the owner plans on the very row the others receive
        self._store(int(epoch), self.me, row.astype(np.float32).astype(float))
        self._sum_db[:] = 0.0
        self._count[:] = 0.0

    def merge(self, block: np.ndarray) -> None:
        """Take the rows of a received block (they belong to the sender's newest epoch)."""
        values = np.asarray(block, dtype=float)
        if values.shape[0] < block_size(self.n):
            return
        tags = np.rint(values[:self.n]).astype(np.int64)
        rows = values[self.n:block_size(self.n)].reshape(self.n, ROW_POSITION + self.n)
        for j in np.flatnonzero(tags >= 0):
            if int(j) != self.me:
                self._store(int(tags[j]), int(j), rows[j])

    def _store(self, epoch: int, node: int, row: np.ndarray) -> None:
        newest = max(self.rows, default=epoch)
        if epoch <= newest - self.keep_epochs:
            return
        self.rows.setdefault(epoch, {}).setdefault(node, np.array(row, dtype=float))
        for old in [e for e in self.rows if e <= max(self.rows) - self.keep_epochs]:
            del self.rows[old]

    def encode(self) -> np.ndarray:
        """The block this node broadcasts: the rows it holds of its newest epoch."""
        tags = np.full(self.n, -1.0)
        body = np.full((self.n, ROW_POSITION + self.n), NO_GAIN_DB)
        if self.rows:
            epoch = max(self.rows)
            for j, row in self.rows[epoch].items():
                tags[j] = float(epoch)
                body[j] = row
        return np.concatenate([tags, body.ravel()])

    def known(self, epoch: int) -> np.ndarray:
        """(N,) bool: whose row of ``epoch`` this node holds."""
        out = np.zeros(self.n, dtype=bool)
        for j in self.rows.get(int(epoch), {}):
            out[j] = True
        return out

    def gain(self, epoch: int) -> np.ndarray:
        """(N, N) linear gains of ``epoch``, G[j, k] from j to k: k's measurement, else j's
        (reciprocity), else 0 (neither hears the other, or neither row is held); diagonal 0."""
        rows_db = np.full((self.n, self.n), NO_GAIN_DB)
        for j, row in self.rows.get(int(epoch), {}).items():
            rows_db[j] = row[ROW_POSITION:]
        measured = rows_db.T  # measured[j, k]: gain j → k as k measured it
        db = np.where(measured > UNHEARD_DB, measured, np.where(rows_db > UNHEARD_DB, rows_db, -np.inf))
        out = np.where(np.isfinite(db), 10.0 ** (np.where(np.isfinite(db), db, 0.0) / 10.0), 0.0)
        np.fill_diagonal(out, 0.0)
        return out

    def positions(self, epoch: int) -> np.ndarray:
        """(N, 3) each node's position at the close of ``epoch`` (NaN where its row is not held)."""
        out = np.full((self.n, ROW_POSITION), np.nan)
        for j, row in self.rows.get(int(epoch), {}).items():
            out[j] = row[:ROW_POSITION]
        return out


__all__ = ["NO_GAIN_DB", "LinkStateTable", "block_size"]
