"""One node's observation and inbox → the `NodeInputs` of its node program, and its broadcast → the air.

`decomposition.runtime.build_inputs` cuts `NodeInputs` out of the true link state; a policy running
in the environment has only its own observation (``swarm_env.environment.spaces``) and the messages
its neighbors sent. This module builds the same record from those alone:

==========================  =======================================================================
NodeInputs field            taken from
==========================  =======================================================================
tx_power_w                  ``L1_physical.tx_power_dbm`` (own radio)
p_min_w, p_max_w            the spec's power limits (tightened by the directive's p_min/p_max_dbm)
position_m                  ``L0_motion.position_m``
channel                     ``L1_physical.sub_band``: the sub-band the env's channel plan gives the
                            node (``swarm_env.network.channels``)
noise_w                     ``L1_physical.noise_dbm``
received_power_w[c]         N + Σ_j ζ(c_j, c)·G_j·p_j over the neighbors j heard this period, with
                            p_j and c_j from their messages and G_j from ``gain_db``
                            (**approximation**: the radio reports only the total interference,
                            not one reading per sub-channel; nodes not heard are missing)
in_links                    one per neighbor j whose message route trailer names this node as
                            its next hop for an active session s this node is on
                            (``hop_index[s] ≥ 1``): gain ``gain_db[j]``, SINR ``sinr_in_db[j]``,
                            I_l = G_j·p_j / SINR_l (p_j from j's message; N + total measured
                            interference when j reports no power), load = Σ of the session
                            rates j's trailer carries (the nominal source rates, relayed hop
                            by hop, one period late per hop)
out_links                   one per distinct next hop of the sessions it forwards: gain
                            ``gain_db`` of that slot (reciprocity), SINR ``sinr_out_db`` (the
                            receiver's feedback), load = Σ of the rates it relays on it
neighbor_gain               ``gain_db`` of every occupied neighbor slot (reciprocity G_ij = G_ji)
next_hop                    ``L3_network.next_hop`` for active sessions it is on, not as destination
source_rate_bps             ``L4_transport.source_rate_bps`` where ``is_source`` and active
destination_of              ``is_destination`` and active
inbox                       ``messages.values`` of valid slots, keyed by ``neighbor_id``, decoded
==========================  =======================================================================

Wire format. The first ``layout.size`` floats are the node program's `MessageLayout`; the policy
appends a route trailer of 3·S floats: the sender's next hop per session (−1 where it forwards
none), the nominal rate r_s it carries on that hop (the WNOS "session rate" message) and its
route distance D_i^s to the session's destination (SwarmControl's price-based Bellman–Ford,
−1 unknown; 0 at the destination). The
interference prices m_l = ψ_l/I_l (1/W, about 10¹⁴ at indoor noise levels) go on the air as m_l·N
and ``received`` as received/N (N the configured effective noise, known to every node), so every
value fits the message box of ±1e6; anything still outside it is clipped and counted.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from controllers.base import Observation, PolicySpec
from decomposition.solvers.base import NO_PRICE, SLOT_WIDTH, InLink, MessageLayout, NodeInputs, OutLink
from swarm_env.environment.spaces import MESSAGE_ABS_MAX
from swarm_env.radio.noise import noise_w as effective_noise_w
from swarm_env.radio.sinr import channel_leakage_matrix

M_SLOT_COLUMN = 4  # (tx, channel, lambda, psi, m): m is scaled by N on the air
TRAILER_PER_SESSION = 4  # next hop, carried rate, route distance, hop count to the destination
# "all_on": links see the SINR the env measures with every transmitter of the last period on the air.
# "mean": airtime-weighted interference, N + Σ_j a_j·ζ·G_j·p_j with a_j = min(1, load_j / R_b) from the
# rates neighbor j says it carries — the mean power a receiver measures under random access, for
# programs whose constraint is an SINR target (min_power) rather than a rate.
INTERFERENCE_MODES = ("all_on", "mean")


def dbm_to_w(dbm: float | np.ndarray) -> np.ndarray:
    return 10.0 ** ((np.asarray(dbm, dtype=float) - 30.0) / 10.0)


def w_to_dbm(w: float) -> float:
    return 10.0 * float(np.log10(max(float(w), 1e-300))) + 30.0


class ObservationCodec:
    """Decodes one node's observation for its node program and encodes the program's broadcast."""

    def __init__(self, spec: PolicySpec, layout: MessageLayout, p_limits_dbm: tuple[float, float] | None = None,
                 *, scheme: str = "swarmcontrol", interference: str = "all_on") -> None:
        if interference not in INTERFERENCE_MODES:
            raise ValueError(f"interference: got {interference!r}; allowed: {', '.join(INTERFERENCE_MODES)}")
        self.interference = interference
        self.spec = spec
        self.layout = layout
        self.num_sessions = spec.num_sessions
        if layout.num_sessions != spec.num_sessions:
            raise ValueError(f"message layout: got {layout.num_sessions} sessions; allowed: the spec's "
                             f"{spec.num_sessions}")
        if spec.message_size < self.required_message_size:
            raise ValueError(
                f"message_size: got {spec.message_size}; allowed: >= {self.required_message_size} for {scheme} "
                f"({layout.size} floats of the node program's message layout + "
                f"{TRAILER_PER_SESSION * spec.num_sessions} of the route trailer); create the env with "
                f"swarm_env.parallel_env(..., "
                f"message_size={self.required_message_size})")
        lo, hi = (spec.p_min_dbm, spec.p_max_dbm) if p_limits_dbm is None else p_limits_dbm
        self.p_min_dbm = float(max(lo, spec.p_min_dbm))
        self.p_max_dbm = float(min(hi, spec.p_max_dbm))
        self.num_channels = int(spec.channel.num_channels)
        self.zeta = channel_leakage_matrix(self.num_channels, spec.channel.adjacent_channel_leakage)
        self.noise_ref_w = float(effective_noise_w(spec.channel))
        self.clipped = 0  # message values clipped into the box so far
        self.sent_power_w: list[float] = []  # the power each broadcast announced, oldest first
        self._age: dict[int, int] = {}  # sender -> age (steps) of its newest message

    @property
    def required_message_size(self) -> int:
        return self.layout.size + TRAILER_PER_SESSION * self.num_sessions

    # -- wire format -----------------------------------------------------------------------------
    def encode(self, message: np.ndarray, next_hop: Mapping[int, int], rates: Mapping[int, float],
               distance: np.ndarray | None = None, hop_count: np.ndarray | None = None) -> np.ndarray:
        """The env's message vector: scaled layout fields, the route trailer, zero padding, clipped."""
        lay, s_count = self.layout, self.num_sessions
        out = np.zeros(self.spec.message_size, dtype=float)
        msg = np.asarray(message, dtype=float).copy()
        slots = msg[lay.slots_start:lay.size].reshape(s_count, SLOT_WIDTH)
        slots[:, M_SLOT_COLUMN] *= self.noise_ref_w
        msg[lay.received] = msg[lay.received] / self.noise_ref_w
        out[:lay.size] = msg
        self.sent_power_w = [*self.sent_power_w[-15:], float(msg[lay.power])]
        hops = np.full(s_count, -1.0)
        carried = np.zeros(s_count)
        for s, nh in next_hop.items():
            hops[s] = float(nh)
            carried[s] = float(rates.get(s, 0.0))
        out[lay.size:lay.size + s_count] = hops
        out[lay.size + s_count:lay.size + 2 * s_count] = carried
        out[lay.size + 2 * s_count:lay.size + 3 * s_count] = -1.0 if distance is None else distance
        out[lay.size + 3 * s_count:lay.size + 4 * s_count] = -1.0 if hop_count is None else hop_count
        out = np.where(np.isfinite(out), out, 0.0)
        outside = np.abs(out) > MESSAGE_ABS_MAX
        self.clipped += int(np.count_nonzero(outside))
        return np.clip(out, -MESSAGE_ABS_MAX, MESSAGE_ABS_MAX).astype(np.float32)

    def decode(self, values: np.ndarray) -> np.ndarray:
        """A received vector back in the node program's units (full length: layout + trailer)."""
        lay, s_count = self.layout, self.num_sessions
        msg = np.asarray(values, dtype=float)[:self.required_message_size].copy()
        slots = msg[lay.slots_start:lay.size].reshape(s_count, SLOT_WIDTH)
        slots[:, M_SLOT_COLUMN] /= self.noise_ref_w
        msg[lay.received] = msg[lay.received] * self.noise_ref_w
        return msg

    def inbox(self, observation: Observation) -> dict[int, np.ndarray]:
        """sender index -> decoded newest message, for the valid slots."""
        ids = np.asarray(observation["L3_network"]["neighbor_id"], dtype=int)
        msgs = observation["messages"]
        valid = np.asarray(msgs["valid"], dtype=bool)
        values = np.asarray(msgs["values"], dtype=float)
        n = self.spec.num_nodes
        ages = np.asarray(msgs["age_steps"], dtype=int)
        kept = [k for k in np.flatnonzero(valid) if 0 <= ids[k] < n and ids[k] != self.spec.index]
        self._age = {int(ids[k]): int(max(ages[k], 1)) for k in kept}
        return {int(ids[k]): self.decode(values[k]) for k in kept}

    def trailer_of(self, message: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(next hop per session, −1 none; rate carried per session) of a decoded message."""
        s_count = self.num_sessions
        t = message[self.layout.size:self.layout.size + 2 * s_count]
        return np.round(t[:s_count]).astype(int), t[s_count:]

    def hop_count_of(self, message: np.ndarray) -> np.ndarray:
        """The sender's hop count to each session's destination over the neighbors it hears (−1: none)."""
        start = self.layout.size + 3 * self.num_sessions
        return message[start:start + self.num_sessions]

    def distance_of(self, message: np.ndarray) -> np.ndarray:
        """The sender's route distance D^s per session (−1: unknown) of a decoded message."""
        start = self.layout.size + 2 * self.num_sessions
        return message[start:start + self.num_sessions]

    # -- what the node knows ---------------------------------------------------------------------
    def channel_of(self, observation: Observation) -> int:
        """The node's sub-band under the env's channel plan, as its radio reports it."""
        if self.num_channels == 1:
            return 0
        band = float(np.asarray(observation["L1_physical"]["sub_band"], dtype=float).reshape(-1)[0])
        return int(np.clip(round(band), 0, self.num_channels - 1))

    def next_hops(self, observation: Observation) -> dict[int, int]:
        """session -> next hop, for the active sessions whose path runs through this node (not its end)."""
        net, tr = observation["L3_network"], observation["L4_transport"]
        n, me = self.spec.num_nodes, self.spec.index
        hops = np.asarray(net["next_hop"], dtype=int)
        on = np.asarray(net["hop_index"], dtype=float) >= 0
        active = np.asarray(tr["session_active"], dtype=bool)
        dest = np.asarray(net["is_destination"], dtype=bool)
        return {s: int(hops[s]) for s in range(self.num_sessions)
                if active[s] and on[s] and not dest[s] and 0 <= hops[s] < n and hops[s] != me}

    def upstream(self, observation: Observation, inbox: Mapping[int, np.ndarray]) -> dict[int, dict[int, float]]:
        """transmitter j -> {session: rate} for the sessions j says it forwards to this node."""
        net, tr = observation["L3_network"], observation["L4_transport"]
        hop_index = np.asarray(net["hop_index"], dtype=float)
        active = np.asarray(tr["session_active"], dtype=bool)
        out: dict[int, dict[int, float]] = {}
        for j, msg in inbox.items():
            hops, rates = self.trailer_of(msg)
            for s in range(self.num_sessions):
                if hops[s] == self.spec.index and active[s] and hop_index[s] >= 1:
                    out.setdefault(j, {})[s] = max(float(rates[s]), 0.0)
        return out

    def carried_rates(self, observation: Observation, upstream: Mapping[int, Mapping[int, float]],
                      own_rates: Mapping[int, float]) -> dict[int, float]:
        """session -> the nominal rate this node carries: its own for sessions it sources, else the upstream's."""
        rates: dict[int, float] = {}
        for per in upstream.values():
            for s, r in per.items():
                rates[s] = max(rates.get(s, 0.0), r)
        rates.update({s: float(r) for s, r in own_rates.items()})
        return rates

    def airtime_of(self, message: np.ndarray) -> float:
        """A neighbor's airtime, for the "mean" interference mode: min(1, Σ carried rates / R_b) (1 in "all_on")."""
        if self.interference == "all_on":
            return 1.0
        _, rates = self.trailer_of(message)
        return float(min(1.0, max(float(np.sum(np.maximum(rates, 0.0))), 0.0) / self.spec.channel.raw_bit_rate_bps))

    def _out_sinr(self, rx: int, gain: float, power_w: float, airtime: float, channel: int,
                  inbox: Mapping[int, np.ndarray], measured: float) -> float:
        """SINR of the link to ``rx``: the receiver's feedback ("all_on"), or this node's signal over the
        mean power the receiver announces on its sub-channel minus this node's own share ("mean")."""
        msg = inbox.get(rx)
        if self.interference == "all_on" or msg is None or not power_w > 0.0:
            return measured
        announced = float(np.asarray(msg[self.layout.received], dtype=float)[channel])
        # the receiver summed the power of this node's broadcast it had then: about 2 message ages ago
        lag = 2 * self._age.get(rx, 1)
        counted = self.sent_power_w[-lag] if len(self.sent_power_w) >= lag else power_w
        interference = max(announced - gain * counted * airtime, self.noise_ref_w)
        return gain * power_w / interference

    def build(self, observation: Observation, inbox: Mapping[int, np.ndarray], step: int) -> NodeInputs:
        """`NodeInputs` from this node's observation and decoded inbox only (module docstring)."""
        spec, me = self.spec, self.spec.index
        phys, net, tr = observation["L1_physical"], observation["L3_network"], observation["L4_transport"]
        ids = np.asarray(net["neighbor_id"], dtype=int)
        slot_of = {int(j): k for k, j in enumerate(ids) if 0 <= j < spec.num_nodes}
        gain = 10.0 ** (np.asarray(phys["gain_db"], dtype=float) / 10.0)
        sinr_in = 10.0 ** (np.asarray(phys["sinr_in_db"], dtype=float) / 10.0)
        sinr_out = 10.0 ** (np.asarray(phys["sinr_out_db"], dtype=float) / 10.0)
        noise = float(dbm_to_w(float(phys["noise_dbm"][0])))
        total_interference = float(dbm_to_w(float(phys["interference_dbm"][0])))
        active = np.asarray(tr["session_active"], dtype=bool)
        is_source = np.asarray(net["is_source"], dtype=bool)
        is_dest = np.asarray(net["is_destination"], dtype=bool)
        source_rate = {s: float(tr["source_rate_bps"][s]) for s in range(self.num_sessions)
                       if is_source[s] and active[s]}
        next_hop = self.next_hops(observation)
        channel = self.channel_of(observation)
        lay = self.layout
        # received power per sub-channel, from the neighbors heard (their power and channel), weighted
        # by their airtime in the "mean" interference mode
        received = np.full(self.num_channels, noise)
        airtime = {j: self.airtime_of(msg) for j, msg in inbox.items()}
        for j, msg in inbox.items():
            k = slot_of.get(j)
            p_j = float(msg[lay.power])
            if k is None or not p_j > 0.0:
                continue
            c_j = int(np.clip(round(float(msg[lay.channel])), 0, self.num_channels - 1))
            received += self.zeta[c_j, :] * gain[k] * p_j * airtime[j]
        upstream = self.upstream(observation, inbox)
        in_links = []
        for j, per in sorted(upstream.items()):
            k = slot_of.get(j)
            if k is None:
                continue
            msg = inbox[j]
            p_j = float(msg[lay.power])
            sinr = float(sinr_in[k])
            interference = gain[k] * p_j / sinr if p_j > 0.0 and sinr > 0.0 else noise + total_interference
            c_j = int(np.clip(round(float(msg[lay.channel])), 0, self.num_channels - 1))
            if self.interference == "mean" and p_j > 0.0:  # the others' mean power on j's sub-channel
                interference = max(received[c_j] - self.zeta[c_j, c_j] * gain[k] * p_j * airtime[j], noise)
                sinr = gain[k] * p_j / interference
            in_links.append(InLink(tx=j, channel=c_j, gain=float(gain[k]), sinr=sinr,
                                   interference_w=float(max(interference, noise)), load_bps=float(sum(per.values())),
                                   sessions=tuple(sorted(per))))
        carried = self.carried_rates(observation, upstream, source_rate)
        by_rx: dict[int, list[int]] = {}
        for s, nh in next_hop.items():
            by_rx.setdefault(nh, []).append(s)
        own_power = float(dbm_to_w(float(phys["tx_power_dbm"][0])))
        own_airtime = min(1.0, sum(carried.values()) / self.spec.channel.raw_bit_rate_bps)
        out_links = tuple(
            OutLink(rx=nh, gain=float(gain[slot_of[nh]]),
                    sinr=self._out_sinr(nh, float(gain[slot_of[nh]]), own_power, own_airtime, channel, inbox,
                                        float(sinr_out[slot_of[nh]])),
                    load_bps=float(sum(carried.get(s, 0.0) for s in sessions)), sessions=tuple(sessions))
            for nh, sessions in sorted(by_rx.items()) if nh in slot_of
        )
        return NodeInputs(
            index=me, step=int(step),
            tx_power_w=float(dbm_to_w(float(phys["tx_power_dbm"][0]))),
            p_min_w=float(dbm_to_w(self.p_min_dbm)), p_max_w=float(dbm_to_w(self.p_max_dbm)),
            position_m=np.asarray(observation["L0_motion"]["position_m"], dtype=float).copy(),
            channel=channel, noise_w=noise, received_power_w=received,
            in_links=tuple(in_links), out_links=out_links,
            neighbor_gain={j: float(gain[k]) for j, k in slot_of.items()},
            next_hop=next_hop, source_rate_bps=source_rate,
            destination_of=tuple(int(s) for s in range(self.num_sessions) if is_dest[s] and active[s]),
            max_speed_mps=float(spec.flight.max_speed_mps), period_s=float(spec.control_period_s),
            inbox={j: msg[:lay.size].copy() for j, msg in inbox.items()},
            queue_bits={s: float(tr["queue_bits"][s]) for s in next_hop},
            forwarded_bps={s: float(tr["forwarded_bps"][s]) for s in next_hop},
        )


__all__ = ["INTERFERENCE_MODES", "NO_PRICE", "TRAILER_PER_SESSION", "ObservationCodec", "dbm_to_w", "w_to_dbm"]
