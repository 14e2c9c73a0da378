"""Best Response (BR): every node optimizes each layer for itself, from its own measurements.

* Routing: a distance-vector hop count per session is flooded in the messages (what any routing
  protocol does); among the neighbors on a fewest-hop route a node picks the one its own outgoing
  link reaches with the best SINR (switching only for a 3 dB gain). No prices, no coordination.
* Power: the selfish target-SINR rule p ← clip(p·γ_sat / SINR_out): just enough power for the node's
  own link to reach γ_sat (14 dB, where 1024-byte GMSK packets stop failing), since more would not
  help that link. (WNOS's best response was simply p_max; this one is stronger: it wastes no power and
  interferes less.) The others' interference is taken as given.
* Transport: loss-driven (TCP-like AIMD in the sources' stacks).
* Motion (free relays): step toward the midpoint of its upstream and downstream neighbors, the point
  maximizing min(SNR_in, SNR_out) when interference is ignored, at most at the speed limit.

Message (2·S floats): the sender's hop count to each session's destination (``UNREACHABLE`` when
it has none) and its next hop per session (−1 for none).
"""

from __future__ import annotations

import numpy as np

from controllers.base import Action, Observation, PolicySpec, hover_action

UNREACHABLE = 1e3
TARGET_SINR_DB = 14.0
SWITCH_MARGIN_DB = 3.0


class BestResponse:
    """Selfish per-layer optimization from local measurements; see the module docstring."""

    def __init__(self, target_sinr_db: float = TARGET_SINR_DB, switch_margin_db: float = SWITCH_MARGIN_DB) -> None:
        self.target_sinr_db = float(target_sinr_db)
        self.switch_margin_db = float(switch_margin_db)

    def reset(self, agent: str, spec: PolicySpec) -> None:
        if spec.message_size < 2 * spec.num_sessions:
            raise ValueError(
                f"message_size: got {spec.message_size}; allowed: >= {2 * spec.num_sessions} (2 per session) "
                "for best_response"
            )
        self.spec = spec

    def act(self, observation: Observation) -> Action:
        spec = self.spec
        s_count, me = spec.num_sessions, spec.index
        action = hover_action(spec, observation)
        net, phys, msgs = observation["L3_network"], observation["L1_physical"], observation["messages"]
        ids = np.asarray(net["neighbor_id"], dtype=int)
        heard = np.asarray(msgs["valid"], dtype=bool) & np.asarray(net["neighbor_in_range"], dtype=bool)
        values = np.asarray(msgs["values"], dtype=float)
        sinr_out = np.asarray(phys["sinr_out_db"], dtype=float)
        next_hop = np.asarray(net["next_hop"], dtype=np.int64).copy()
        hops = np.full(s_count, UNREACHABLE)
        for s, info in enumerate(spec.sessions):
            if info.destination == me:
                hops[s] = 0.0
                continue
            advertised = np.where(heard, values[:, s], UNREACHABLE)
            best = advertised.min() if advertised.size else UNREACHABLE
            if best >= UNREACHABLE - 1:
                continue  # nothing heard yet: keep the start-up route
            hops[s] = best + 1.0
            on_shortest = np.flatnonzero(advertised == best)
            choice = on_shortest[np.argmax(sinr_out[on_shortest])]
            current = np.flatnonzero((ids == next_hop[s]) & heard)
            keep = current.size and advertised[current[0]] == best and (
                sinr_out[choice] < sinr_out[current[0]] + self.switch_margin_db)
            if not keep:
                next_hop[s] = ids[choice]
        action["next_hop"] = next_hop
        # power: selfish target SINR on the link this node transmits on (the first session it forwards)
        forwarding = [s for s in range(s_count) if spec.sessions[s].destination != me and next_hop[s] < spec.num_nodes]
        carrying = np.asarray(observation["L4_transport"]["queue_bits"]) > 0
        busy = [s for s in forwarding if carrying[s] or net["is_source"][s]]
        if busy:
            slot = np.flatnonzero(ids == next_hop[busy[0]])
            if slot.size:
                power = float(phys["tx_power_dbm"][0]) + self.target_sinr_db - float(sinr_out[slot[0]])
                action["tx_power_dbm"] = np.array([np.clip(power, spec.p_min_dbm, spec.p_max_dbm)], dtype=np.float32)
        if not spec.hold:
            action.update(self._midpoint_motion(observation, next_hop, values, heard, ids))
        message = np.zeros(spec.message_size, dtype=np.float32)
        message[:s_count] = hops
        message[s_count:2 * s_count] = np.where(next_hop < spec.num_nodes, next_hop, -1)
        action["message"] = message
        return action

    def _midpoint_motion(self, observation: Observation, next_hop: np.ndarray, values: np.ndarray,
                         heard: np.ndarray, ids: np.ndarray) -> Action:
        """Velocity toward the midpoint of the upstream and downstream neighbors of the first session it relays."""
        spec, me = self.spec, self.spec.index
        s_count = spec.num_sessions
        positions = np.asarray(observation["L3_network"]["neighbor_position_m"], dtype=float)
        here = np.asarray(observation["L0_motion"]["position_m"], dtype=float)
        for s in range(s_count):
            upstream = np.flatnonzero(heard & (values[:, s_count + s] == me))
            down = np.flatnonzero(heard & (ids == next_hop[s]))
            if upstream.size and down.size:
                target = 0.5 * (positions[upstream[0]] + positions[down[0]])
                step = target - here
                speed = np.linalg.norm(step) / spec.control_period_s
                vmax = spec.flight.max_speed_mps
                velocity = step / spec.control_period_s * (min(1.0, vmax / speed) if speed > 0 else 0.0)
                return {"motion_mode": 1, "velocity_mps": velocity.astype(np.float32)}
        return {}
