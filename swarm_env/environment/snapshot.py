"""A frozen record of the true world state, for logging, experiments and tests (never for policies)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Snapshot:
    """The simulator's ground truth after a step. Index order of every array is ``node_ids``."""

    time_s: float
    step: int
    node_ids: tuple[str, ...]
    session_ids: tuple[str, ...]
    positions_m: np.ndarray  # (N, 3)
    velocities_mps: np.ndarray  # (N, 3)
    tx_power_w: np.ndarray  # (N,)
    airtime: np.ndarray  # (N,) fraction of the period each node's radio carried data
    on_air: np.ndarray  # (N,) fraction of the period each node interfered (FDM: 1 with traffic, else 0)
    channel: np.ndarray  # (N,) sub-channel of each transmitter
    gain: np.ndarray  # (N, N) linear, gain[i, k] from i to k
    noise_w: float
    interference_w: np.ndarray  # (N, N) interference seen by link i -> k
    sinr: np.ndarray  # (N, N) linear, every node that transmitted last period counted as on the air
    # (N, N) GMSK goodput of link i -> k: on links of current routes the expectation over the
    # interferers' on/off states (what the data plane used); elsewhere with every interferer on
    goodput_bps: np.ndarray
    capacity_bps: np.ndarray  # (N, N) the optimizers' smooth capacity model
    routes: np.ndarray  # (S, N) next hop per session per node, -1 = none
    paths: tuple[tuple[int, ...] | None, ...]  # per session, source..destination, None when broken
    queues_bits: np.ndarray  # (S, N)
    source_rate_bps: np.ndarray  # (S,)
    session_active: np.ndarray  # (S,) bool
    session_throughput_bps: np.ndarray  # (S,) delivered to the destinations this period
    forwarded_bps: np.ndarray  # (S, N)
    dropped_bps: np.ndarray  # (S, N)
    objective: str
    objective_value: float

    @property
    def total_throughput_bps(self) -> float:
        return float(np.sum(self.session_throughput_bps))

    def freeze(self) -> Snapshot:
        """Make every array read-only so a logged snapshot cannot be altered later."""
        for value in self.__dict__.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return self
