"""The node's network and transport layers: next hop per session and source rates, applied to the
radio's data plane (for the simulated radio, the medium's fluid data plane)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pps_bridge.errors import bridge_error
from pps_bridge.radio import SimulatedRadio


class NetworkTransport:
    """The node's forwarding table (next hop per session) and sending rates, applied to the radio's
    data plane (the medium's fluid data plane for the simulated radio)."""

    def __init__(self, num_nodes: int, num_sessions: int) -> None:
        self.num_nodes = num_nodes
        self.next_hop = np.full(num_sessions, num_nodes, dtype=np.int64)
        self.set_rate = np.zeros(num_sessions, dtype=np.int8)
        self.source_rate_bps = np.zeros(num_sessions)

    def update(self, next_hop: Any, set_rate: Any, source_rate_bps: Any) -> None:
        hop = np.asarray(next_hop, dtype=np.int64)
        if hop.shape != self.next_hop.shape or ((hop < 0) | (hop > self.num_nodes)).any():
            raise bridge_error("next_hop", hop.tolist(), f"{len(self.next_hop)} node indices in [0, {self.num_nodes}]")
        self.next_hop = hop
        self.set_rate = np.asarray(set_rate, dtype=np.int8)
        self.source_rate_bps = np.asarray(source_rate_bps, dtype=float)

    def apply(self, radio: SimulatedRadio, period: int, samples: bool = False) -> None:
        radio.send_settings(period, self.next_hop, self.set_rate, self.source_rate_bps, samples=samples)
