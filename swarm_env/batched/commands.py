"""All agents' commands in B worlds: `swarm_env.environment.actions.Commands` with a leading world axis."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarm_env.environment.actions import Commands
from swarm_env.errors import ActionError, field_error

KEEP_SUB_BAND_REQUEST = -2  # a world whose command has no sub_band keeps its last request


@dataclass(frozen=True)
class BatchedCommands:
    """Every field of `Commands` with a leading world axis (B, ...)."""

    motion_mode: np.ndarray  # (B, N) int
    velocity_mps: np.ndarray  # (B, N, 3)
    position_m: np.ndarray  # (B, N, 3)
    tx_power_dbm: np.ndarray  # (B, N)
    next_hop: np.ndarray  # (B, S, N) int, -1 = none
    set_rate: np.ndarray  # (B, S) bool
    source_rate_bps: np.ndarray  # (B, S)
    messages: np.ndarray  # (B, N, M) float32
    # (B, N) int, -1 = the channel plan's rule, KEEP_SUB_BAND_REQUEST = keep the last request; None = keep all
    sub_band: np.ndarray | None = None

    @classmethod
    def stack(cls, commands: Sequence[Commands]) -> BatchedCommands:
        """One `Commands` per world, stacked (a world without ``sub_band`` keeps its last request,
        `KEEP_SUB_BAND_REQUEST`, when another world makes one)."""
        if not commands:
            raise field_error("commands", "an empty sequence", "one Commands per world", ActionError)
        bands = [c.sub_band for c in commands]
        sub_band = None
        if any(b is not None for b in bands):
            n = commands[0].motion_mode.shape[0]
            keep = np.full(n, KEEP_SUB_BAND_REQUEST, dtype=np.int64)
            sub_band = np.stack([keep if b is None else np.asarray(b, dtype=np.int64) for b in bands])
        return cls(*(np.stack([getattr(c, name) for c in commands]) for name in (
            "motion_mode", "velocity_mps", "position_m", "tx_power_dbm", "next_hop", "set_rate",
            "source_rate_bps", "messages")), sub_band=sub_band)

    def world(self, k: int) -> Commands:
        """World k's commands in the single world's form."""
        return Commands(
            motion_mode=self.motion_mode[k], velocity_mps=self.velocity_mps[k], position_m=self.position_m[k],
            tx_power_dbm=self.tx_power_dbm[k], next_hop=self.next_hop[k], set_rate=self.set_rate[k],
            source_rate_bps=self.source_rate_bps[k], messages=self.messages[k],
            sub_band=None if self.sub_band is None or np.all(self.sub_band[k] == KEEP_SUB_BAND_REQUEST)
            else self.sub_band[k])

    def check(self, num_worlds: int, num_nodes: int, num_sessions: int, message_size: int) -> None:
        """Every array has its (B, ...) shape, else an `ActionError` naming the field and the shape."""
        b, n, s = num_worlds, num_nodes, num_sessions
        shapes = {
            "motion_mode": (b, n), "velocity_mps": (b, n, 3), "position_m": (b, n, 3), "tx_power_dbm": (b, n),
            "next_hop": (b, s, n), "set_rate": (b, s), "source_rate_bps": (b, s), "messages": (b, n, message_size),
        }
        if self.sub_band is not None:
            shapes["sub_band"] = (b, n)
        for name, shape in shapes.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise field_error(f"commands.{name}.shape", got, f"{shape} (worlds first)", ActionError)
