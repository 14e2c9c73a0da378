"""Observation and action spaces of one agent (one node).

Observation (the node's register-plane view, DESIGN §3; K neighbor slots, S sessions, M floats
per message):

* ``L0_motion``: ``position_m`` (3), ``velocity_mps`` (3), ``battery_fraction`` (1),
  ``hold`` (1: 1 when the node may not move — hold mode or a ground node).
* ``L1_physical``: ``tx_power_dbm`` (1), ``sub_band`` (1: the channel plan's sub-band of the node's
  radio), ``noise_dbm`` (1: thermal + background),
  ``interference_dbm`` (1: total power received from the other active transmitters),
  per neighbor slot ``gain_db`` (K: channel gain neighbor → me), ``sinr_in_db`` (K: SINR of the
  link neighbor → me), ``sinr_out_db`` (K: SINR of the link me → neighbor, as fed back by the
  neighbor).
* ``L3_network``: ``neighbor_id`` (K: node index, N = empty slot), ``neighbor_in_range`` (K),
  ``neighbor_position_m`` (K×3) and ``neighbor_distance_m`` (K), learned from the neighbor's
  beacons, so zeros for neighbors out of radio range; gains and SINRs above are measured for every
  slot (a known preamble is detected below the SNR needed to decode a packet),
  ``next_hop`` (S: node index, N = none), ``hop_index`` (S: position on the session's path,
  −1 off the path), ``role`` (4: one-hot source/relay/destination/ground), ``is_source`` (S),
  ``is_destination`` (S).
* ``L4_transport``: ``session_active`` (S), ``source_rate_bps`` (S: the rate this node sends at,
  0 where it is not the source), ``queue_bits`` (S: its own queues), ``throughput_bps`` (S: the
  end-to-end delivered rate, known to the session's source (ACKs) and destination, 0 elsewhere),
  ``forwarded_bps`` (S: what it transmitted), ``dropped_bps`` (S: its own buffer overflow).
* ``messages``: ``values`` (K×M: the newest message from each neighbor slot), ``valid`` (K),
  ``age_steps`` (K: −1 where invalid).

Action:

* ``motion_mode``: 0 hover in place, 1 velocity setpoint, 2 position setpoint (ignored for
  hold-mode and ground nodes).
* ``velocity_mps`` (3), ``position_m`` (3, world frame, z up): the setpoints, like MAVLink's
  ``SET_POSITION_TARGET_LOCAL_NED``.
* ``tx_power_dbm`` (1) within the node's power limits.
* ``next_hop`` (S): node index of the next hop for each session; N, or the node's own index,
  means none (a destination's entry is ignored).
* ``set_rate`` (S) and ``source_rate_bps`` (S): where ``set_rate`` is 1 and this node is the
  session's source, the controller sets the rate; elsewhere AIMD (TCP-like) sets it.
* ``message`` (M): the float vector broadcast to the neighbors this step.
* ``sub_band`` (in the FDM world, or with ``sub_band_actions=True``): the sub-band this node's radio
  asks for, 0 … K−1, or K for the channel plan's rule. The plan honours it unless it would give two
  in-links of one receiver one band (`swarm_env.network.channels`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from swarm_env.environment.config import EnvConfig
from swarm_env.scenario import Scenario

DB_FLOOR = -200.0
SINR_DB_RANGE = (-100.0, 100.0)
MAX_SPEED_OBS_MPS = 10.0
POSITION_MARGIN_M = 5.0
MESSAGE_ABS_MAX = 1e6
MAX_AGE_OBS = 1_000_000


@dataclass(frozen=True)
class Layout:
    """The sizes every per-agent array has: N nodes, S sessions, K neighbor slots, M message floats."""

    num_nodes: int
    num_sessions: int
    num_slots: int
    message_size: int

    @classmethod
    def of(cls, scenario: Scenario, config: EnvConfig) -> Layout:
        n = scenario.num_nodes
        return cls(n, len(scenario.sessions), min(config.max_neighbors, n - 1), config.message_size)


def _box(low, high, shape) -> spaces.Box:
    return spaces.Box(low=np.broadcast_to(np.asarray(low, dtype=np.float32), shape).copy(),
                      high=np.broadcast_to(np.asarray(high, dtype=np.float32), shape).copy(),
                      shape=shape, dtype=np.float32)


def observation_space(scenario: Scenario, config: EnvConfig, agent_index: int) -> spaces.Dict:
    lay = Layout.of(scenario, config)
    n, s, k, m = lay.num_nodes, lay.num_sessions, lay.num_slots, lay.message_size
    node = scenario.nodes[agent_index]
    lo = np.minimum(np.asarray(scenario.bounds.min_m) - POSITION_MARGIN_M, 0.0)
    hi = np.asarray(scenario.bounds.max_m) + POSITION_MARGIN_M
    raw_bps = scenario.channel.raw_bit_rate_bps
    max_rate = max(sess.max_rate_bps for sess in scenario.sessions)
    buffer_bits = scenario.network.buffer_bits
    return spaces.Dict({
        "L0_motion": spaces.Dict({
            "position_m": _box(lo, hi, (3,)),
            "velocity_mps": _box(-MAX_SPEED_OBS_MPS, MAX_SPEED_OBS_MPS, (3,)),
            "battery_fraction": _box(0.0, 1.0, (1,)),
            "hold": _box(0.0, 1.0, (1,)),
        }),
        "L1_physical": spaces.Dict({
            "tx_power_dbm": _box(node.p_min_dbm, node.p_max_dbm, (1,)),
            "sub_band": _box(0.0, float(scenario.channel.num_channels - 1), (1,)),
            "noise_dbm": _box(DB_FLOOR, 0.0, (1,)),
            "interference_dbm": _box(DB_FLOOR, 60.0, (1,)),
            "gain_db": _box(DB_FLOOR, 0.0, (k,)),
            "sinr_in_db": _box(*SINR_DB_RANGE, (k,)),
            "sinr_out_db": _box(*SINR_DB_RANGE, (k,)),
        }),
        "L3_network": spaces.Dict({
            "neighbor_id": spaces.MultiDiscrete(np.full(k, n + 1)),
            "neighbor_in_range": spaces.MultiBinary(k),
            "neighbor_position_m": _box(lo, hi, (k, 3)),
            "neighbor_distance_m": _box(0.0, float(np.linalg.norm(hi - lo)), (k,)),
            "next_hop": spaces.MultiDiscrete(np.full(s, n + 1)),
            "hop_index": _box(-1.0, float(n), (s,)),
            "role": spaces.MultiBinary(4),
            "is_source": spaces.MultiBinary(s),
            "is_destination": spaces.MultiBinary(s),
        }),
        "L4_transport": spaces.Dict({
            "session_active": spaces.MultiBinary(s),
            "source_rate_bps": _box(0.0, max_rate, (s,)),
            "queue_bits": _box(0.0, buffer_bits, (s,)),
            "throughput_bps": _box(0.0, raw_bps, (s,)),
            "forwarded_bps": _box(0.0, raw_bps, (s,)),
            "dropped_bps": _box(0.0, max(max_rate, raw_bps) + buffer_bits / scenario.control_period_s, (s,)),
        }),
        "messages": spaces.Dict({
            "values": _box(-MESSAGE_ABS_MAX, MESSAGE_ABS_MAX, (k, m)),
            "valid": spaces.MultiBinary(k),
            "age_steps": _box(-1.0, MAX_AGE_OBS, (k,)),
        }),
    })


def has_sub_band_action(scenario: Scenario, config: EnvConfig) -> bool:
    """Whether the action space carries ``sub_band``: as configured, else in the FDM world."""
    if config.sub_band_actions is None:
        return scenario.channel.mac == "fdm"
    return bool(config.sub_band_actions)


def action_space(scenario: Scenario, config: EnvConfig, agent_index: int) -> spaces.Dict:
    lay = Layout.of(scenario, config)
    n, s, m = lay.num_nodes, lay.num_sessions, lay.message_size
    node = scenario.nodes[agent_index]
    vmax = scenario.flight.max_speed_mps
    extra = {"sub_band": spaces.Discrete(scenario.channel.num_channels + 1)} if has_sub_band_action(
        scenario, config) else {}
    return spaces.Dict({
        "motion_mode": spaces.Discrete(3),
        "velocity_mps": _box(-vmax, vmax, (3,)),
        "position_m": _box(scenario.bounds.min_m, scenario.bounds.max_m, (3,)),
        "tx_power_dbm": _box(node.p_min_dbm, node.p_max_dbm, (1,)),
        "next_hop": spaces.MultiDiscrete(np.full(s, n + 1)),
        "set_rate": spaces.MultiBinary(s),
        "source_rate_bps": _box([x.min_rate_bps for x in scenario.sessions],
                                [x.max_rate_bps for x in scenario.sessions], (s,)),
        "message": _box(-MESSAGE_ABS_MAX, MESSAGE_ABS_MAX, (m,)),
        **extra,
    })
