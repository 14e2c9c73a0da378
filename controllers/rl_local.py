"""The RL view of one node, built from that node's Dict observation alone (what a controller sees).

`swarm_env.rl_env` cuts each agent's RL observation from its Dict observation plus the routing
table (route facts a path-vector protocol would give a node). A controller has no routing table,
so a policy that must run as the ``rl`` controller acts on the *local* form of the RL observation:

* ``sessions[j].forwards`` comes from the Dict observation's ``hop_index`` (the node is on the
  session's complete route, destination excluded) instead of the routing table's walk;
* ``sessions[j].has_route`` and ``sessions[j].hops_to_destination`` (other nodes' routes) are zero;
* the next-hop mask (`local_mask`) keeps the view's rules that need only local facts (empty slots,
  sessions the node does not forward, neighbours it does not hear) and drops the loop rule, which
  needs the neighbours' routes. In training the view's own mask is intersected with it.

`localize` turns a view observation into its local form; `LocalRLView` builds the same vector from
a Dict observation (tested equal, step by step) and maps an RL action back to a Dict action
starting from `controllers.base.hover_action`, as the view starts from the env's ``keep_action``.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np

from controllers.base import Action, Observation, PolicySpec, hover_action
from swarm_env.environment.actions import MOTION_VELOCITY
from swarm_env.environment.observations import ROLE_ORDER, VIEW_FIELDS
from swarm_env.errors import field_error
from swarm_env.wrappers.rl import MESSAGE_MODES, outgoing_message
from swarm_env.wrappers.rl_encode import RLStatics, encode_observations, route_facts
from swarm_env.wrappers.rl_layout import RLLayout

NON_LOCAL_SESSION_FEATURES = ("has_route", "hops_to_destination")


def _session_index(layout: RLLayout, name: str) -> np.ndarray:
    sl = layout.observation_slices()
    return np.array([sl[f"sessions[{j}].{name}"].start for j in range(layout.session_slots)])


def _neighbor_index(layout: RLLayout, name: str) -> np.ndarray:
    sl = layout.observation_slices()
    return np.array([sl[f"neighbors[{k}].{name}"].start for k in range(layout.neighbor_slots)])


def localize(observation: np.ndarray, layout: RLLayout) -> np.ndarray:
    """The local form of RL observations (..., D): ``forwards`` from ``hop_index``, route facts zeroed."""
    out = np.array(observation, dtype=np.float32, copy=True)
    present = out[..., _session_index(layout, "present")] > 0
    on_route = out[..., _session_index(layout, "hop_index")] >= 0
    is_dest = out[..., _session_index(layout, "is_destination")] > 0
    out[..., _session_index(layout, "forwards")] = (present & on_route & ~is_dest).astype(np.float32)
    for name in NON_LOCAL_SESSION_FEATURES:
        out[..., _session_index(layout, name)] = 0.0
    return out


def local_mask(observation: np.ndarray, layout: RLLayout) -> np.ndarray:
    """The (..., S, K+1) next-hop mask a node can check itself, from a `localize`d observation."""
    forwards = observation[..., _session_index(layout, "forwards")] > 0  # (..., S)
    present = observation[..., _neighbor_index(layout, "present")] > 0  # (..., K)
    hears = observation[..., _neighbor_index(layout, "in_range")] > 0
    hop = forwards[..., :, None] & (present & hears)[..., None, :]
    keep = np.ones((*hop.shape[:-1], 1), dtype=bool)
    return np.concatenate([hop, keep], axis=-1).astype(np.int8)


def layout_of(spec: PolicySpec, neighbor_slots: int, session_slots: int) -> RLLayout:
    """The RL layout of the env a spec comes from (what `check_compatible` compares a model with)."""
    space = spec.action_space
    band = int(space["sub_band"].n) if "sub_band" in space.spaces else 0
    return RLLayout(neighbor_slots, session_slots, spec.message_size, band)


class LocalRLView:
    """One node's RL observation and action map, from its Dict observation only (module docstring).

    It runs the RL view's own encoder over this one node, with a routing table that holds only what
    the node knows (its next hops and its position on each route); what that table cannot know is
    then overwritten by `localize`, so no other node's route reaches the policy.
    """

    def __init__(self, spec: PolicySpec, layout: RLLayout, power_step_db: float, rate_step_octaves: float,
                 messages: str = "on") -> None:
        if messages not in MESSAGE_MODES:
            raise field_error("messages", messages, MESSAGE_MODES)
        self.spec, self.layout, self.messages = spec, layout, messages
        self.power_step_db, self.rate_step_octaves = float(power_step_db), float(rate_step_octaves)
        n, i = spec.num_nodes, spec.index
        sources = np.array([s.source for s in spec.sessions], dtype=np.int64)
        destinations = np.array([s.destination for s in spec.sessions], dtype=np.int64)
        lo, hi = np.asarray(spec.bounds_min_m, dtype=float), np.asarray(spec.bounds_max_m, dtype=float)
        own = np.zeros(n)
        own[i] = spec.p_max_dbm
        role = np.zeros(n, dtype=np.int64)
        role[i] = ROLE_ORDER.index(spec.role)
        K, S = layout.neighbor_slots, layout.session_slots
        self._statics = RLStatics(  # what the encoder needs, as this node knows it (its own p_max and role)
            layout=layout, num_nodes=n, sources=sources, destinations=destinations, p_max_dbm=own,
            min_rate_bps=np.array([s.min_rate_bps for s in spec.sessions], dtype=float),
            raw_bps=float(spec.channel.raw_bit_rate_bps), packet_bits=float(spec.channel.packet_bits),
            centre_m=(lo + hi) / 2.0, half_extent_m=np.maximum((hi - lo) / 2.0, 1e-9),
            position_scale_m=float(max(np.max(hi - lo), 1e-9)), max_speed_mps=float(spec.flight.max_speed_mps),
            num_bands=max(int(spec.channel.num_channels), 1), role_index=role, next_hop_mask="local",
        )
        self._slot_nodes = np.full(K, -1, dtype=np.int64)
        self._slot_sessions = np.full(S, -1, dtype=np.int64)
        self._sources, self._destinations = sources, destinations
        self._band_request: int | None = None

    def _routing(self, observation: Observation) -> SimpleNamespace:
        """A routing table holding only this node's facts: its next hops, and for each session whose
        route it is on, a stand-in chain from the source so that its position on the route is right."""
        spec, i, n = self.spec, self.spec.index, self.spec.num_nodes
        net = observation["L3_network"]
        next_hop = np.full((spec.num_sessions, n), -1, dtype=np.int64)
        own_hops = np.asarray(net["next_hop"], dtype=np.int64)
        next_hop[:, i] = np.where(own_hops >= n, -1, own_hops)
        for s, pos in enumerate(np.asarray(net["hop_index"], dtype=float)):
            src, dst = int(self._sources[s]), int(self._destinations[s])
            if pos <= 0 or i == dst:
                continue
            others = [v for v in range(n) if v not in (i, src, dst)][: int(pos) - 1]
            chain = [src, *others, i]
            for a, b in itertools.pairwise(chain):
                next_hop[s, a] = b
        in_range = np.zeros((n, n), dtype=bool)
        in_range[i, np.asarray(net["neighbor_id"], dtype=np.int64)] = np.asarray(net["neighbor_in_range"]) > 0
        return SimpleNamespace(next_hop=next_hop, in_range=in_range)

    def observe(self, observation: Observation) -> tuple[np.ndarray, np.ndarray]:
        """(the local RL observation vector, the local next-hop mask) of this node."""
        routing = self._routing(observation)
        arrays = {(group, key): np.asarray(observation[group][key])[None] for group, keys in VIEW_FIELDS
                  for key in keys}
        facts = route_facts(routing.next_hop, self._sources, self._destinations)
        enc = encode_observations(self._statics, arrays, np.array([self.spec.index]), np.zeros(1, dtype=np.int64),
                                  tuple(f[None] for f in facts), routing.in_range[None])
        self._slot_nodes, self._slot_sessions = enc.slot_nodes[0], enc.slot_sessions[0]
        vec = localize(enc.vector[0], self.layout)
        return vec, local_mask(vec, self.layout)

    def slot_nodes(self) -> np.ndarray:
        return self._slot_nodes

    def slot_sessions(self) -> np.ndarray:
        return self._slot_sessions

    def dict_action(self, observation: Observation, continuous: np.ndarray, discrete: np.ndarray,
                    mask: np.ndarray) -> Action:
        """The Dict action an RL action stands for (as `RLParallelEnv.dict_action`, from `hover_action`);
        a next-hop choice outside ``mask`` keeps the current hop."""
        spec, lay = self.spec, self.layout
        c = lay.continuous_slices()
        cont = np.clip(np.asarray(continuous, dtype=float), -1.0, 1.0)
        out = hover_action(spec, observation)
        step = float(cont[c["power_step"]][0])
        if step != 0.0:
            power = float(out["tx_power_dbm"][0]) + step * self.power_step_db
            out["tx_power_dbm"] = np.array([np.clip(power, spec.p_min_dbm, spec.p_max_dbm)], dtype=np.float32)
        rates = np.asarray(observation["L4_transport"]["source_rate_bps"], dtype=float)
        for j, s in enumerate(self.slot_sessions()):
            u = float(cont[c["rate_step"]][j])
            if s >= 0 and u != 0.0 and self._sources[s] == spec.index:
                info = spec.sessions[s]
                rate = rates[s] * 2.0 ** (u * self.rate_step_octaves)
                out["set_rate"][s] = 1
                out["source_rate_bps"][s] = np.float32(np.clip(rate, info.min_rate_bps, info.max_rate_bps))
        velocity = cont[c["velocity"]]
        if np.any(velocity != 0.0):
            out["motion_mode"] = MOTION_VELOCITY
            out["velocity_mps"] = (velocity * spec.flight.max_speed_mps).astype(np.float32)
        out["message"] = outgoing_message(cont[c["message"]], self.messages)
        next_hop = np.array(out["next_hop"], dtype=np.int64)
        for j in range(lay.session_slots):
            choice = int(discrete[j])
            if choice != lay.keep_hop and mask[j, choice]:
                next_hop[self.slot_sessions()[j]] = self.slot_nodes()[choice]
        out["next_hop"] = next_hop
        if "sub_band" in spec.action_space.spaces:
            band, keep = int(discrete[lay.session_slots]), int(spec.action_space["sub_band"].n) - 1
            if band != keep:
                self._band_request = band
            out["sub_band"] = keep if self._band_request is None else self._band_request
        return out
