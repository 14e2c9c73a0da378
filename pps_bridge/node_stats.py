"""The counters one node keeps (what its status file reports); shared by the node's parts."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class NodeStats:
    periods: int = 0
    decision_failures: int = 0
    failsafe_events: list[tuple[float, str, str]] = field(default_factory=list)
    act_time_s: list[float] = field(default_factory=list)
    telemetry_age_at_setpoint_s: list[float] = field(default_factory=list)
    rounds: list[dict[str, Any]] = field(default_factory=list)  # per period: what the decision used
    late_messages: int = 0  # peer messages that arrived after the round they were meant for was decided
    deadline_misses: int = 0  # rounds decided at the deadline without every expected neighbor's message
    peer_wait_s: list[float] = field(default_factory=list)  # per round: measurement → decision wait
    beacons_sent: int = 0
    beacons_received: int = 0
    separation_updates: int = 0  # filtered velocity setpoints sent (the barrier bound)
    lockstep_ticks: int = 0  # physics steps flown in lockstep
    lockstep_beacon_misses: int = 0  # steps flown without a near neighbor's beacon of that step
    mode_requests: int = 0  # DO_SET_MODE sent by the supervisor (never waited for)
