"""The per-agent policy protocol and the static facts a policy may know about its node.

A policy acts for one agent. At reset it receives a `PolicySpec`: its own identity and hardware, the
session table and the channel constants an operator configures before a mission. During the episode
it sees only its observation (its own register-plane view and the messages it received). Nothing
else of other nodes reaches it: that is the information-locality guarantee the tests check.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import FlightLimits

Action = dict[str, Any]
Observation = Mapping[str, Any]


@dataclass(frozen=True)
class SessionInfo:
    """One session as configured: endpoints (node indices) and rate limits."""

    id: str
    source: int
    destination: int
    min_rate_bps: float
    max_rate_bps: float


@dataclass(frozen=True)
class PolicySpec:
    """What a node knows before the mission starts (configuration, not measurements)."""

    agent: str
    index: int
    node_ids: tuple[str, ...]
    role: str
    hold: bool  # hold mode or a ground node: it may not move
    p_min_dbm: float
    p_max_dbm: float
    sessions: tuple[SessionInfo, ...]
    channel: ChannelParams
    flight: FlightLimits
    bounds_min_m: tuple[float, float, float]
    bounds_max_m: tuple[float, float, float]
    control_period_s: float
    message_size: int
    observation_space: spaces.Dict
    action_space: spaces.Dict

    @property
    def num_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def num_sessions(self) -> int:
        return len(self.sessions)

    def sources_of(self) -> tuple[int, ...]:
        """The sessions this node is the source of."""
        return tuple(s for s, info in enumerate(self.sessions) if info.source == self.index)


def spec_for(env: Any, agent: str) -> PolicySpec:
    """Build an agent's spec from a `SwarmParallelEnv` (or anything with ``scenario`` and spaces)."""
    sc = env.scenario
    index = sc.node_ids.index(agent)
    node = sc.nodes[index]
    src, dst = sc.session_endpoints()
    sessions = tuple(
        SessionInfo(s.id, int(src[j]), int(dst[j]), s.min_rate_bps, s.max_rate_bps)
        for j, s in enumerate(sc.sessions)
    )
    return PolicySpec(
        agent=agent, index=index, node_ids=sc.node_ids, role=node.role, hold=not node.movable,
        p_min_dbm=node.p_min_dbm, p_max_dbm=node.p_max_dbm, sessions=sessions, channel=sc.channel,
        flight=sc.flight, bounds_min_m=sc.bounds.min_m, bounds_max_m=sc.bounds.max_m,
        control_period_s=sc.control_period_s, message_size=env.layout.message_size,
        observation_space=env.observation_space(agent), action_space=env.action_space(agent),
    )


@runtime_checkable
class Policy(Protocol):
    """One agent's controller: configured once per episode, then one action per control period."""

    def reset(self, agent: str, spec: PolicySpec) -> None: ...

    def act(self, observation: Observation) -> Action: ...


def hover_action(spec: PolicySpec, observation: Observation) -> Action:
    """An action that keeps everything the observation shows: hover, same power, same next hops,
    AIMD rates, silence. Policies start from it and change what they control."""
    net = observation["L3_network"]
    phys = observation["L1_physical"]
    motion = observation["L0_motion"]
    space = spec.action_space
    rule = {"sub_band": space["sub_band"].n - 1} if "sub_band" in space.spaces else {}  # the plan decides
    return {
        "motion_mode": 0,
        "velocity_mps": np.zeros(3, dtype=np.float32),
        "position_m": np.clip(np.asarray(motion["position_m"], dtype=np.float32),
                              space["position_m"].low, space["position_m"].high),
        "tx_power_dbm": np.asarray(phys["tx_power_dbm"], dtype=np.float32).copy(),
        "next_hop": np.asarray(net["next_hop"], dtype=np.int64).copy(),
        "set_rate": np.zeros(spec.num_sessions, dtype=np.int8),
        "source_rate_bps": np.array([s.min_rate_bps for s in spec.sessions], dtype=np.float32),
        "message": np.zeros(spec.message_size, dtype=np.float32),
        **rule,
    }
