"""Min-power node program (MATH.md §2 P2/P3): min Σ p_i s.t. SINR_l ≥ γ on the active links.

Transmitter part (node i, if it optimizes its power). Linearizing link l's constraint
θ_l = G_l·p_i − γ·I_l ≥ 0 with the others' interference fixed at the measured value gives the
decomposed LP's best response (Foschini–Miljanic)

    p_i ← clip(max_{l: tx(l)=i} γ·I_l / G_l) = clip(max_l γ·p_i / SINR_l),

with I_l = N + Σ_j F_lj·p_j measured at the receiver (fed back as the link's SINR). The LP dual of the
binding link follows from stationarity of L = Σ p − Σ λ_l θ_l in p_i:

    λ_l = (1 + Σ_{k: tx(k)≠i} μ_k·ζ(c_i, c_k)·G_{i,rx(k)}) / G_l,   μ_k = γ·λ_k,

0 for the other out-links of i and when p_i sits at p_min with slack; λ_l·G_l is capped at
``DUAL_CAP`` so an infeasible γ (ρ(DF) ≥ 1: the duals diverge) keeps finite messages. It is a Jacobi sweep of the
dual system, whose fixed point is the exact LP dual (the KKT conditions) while ρ(DF) < 1. The node
sends λ_l to its receiver (``out_price``); receivers broadcast μ_l = γ·λ_l — the marginal power
cost of one watt more interference at them — in their in-link slots (field m; λ and ψ = μ too).

Routing (a source that chooses among next-hop candidates): the price-weighted power cost of
reaching candidate n and going on from there,

    cost(n) = p_req(i→n)·(1 + Σ_k μ_k·F_{k,i}) + D_n^s,   p_req = γ·(R_n − G_{i,n}·p_i)/G_{i,n},

where R_n is the total power n measures on i's sub-channel (``received``) and D_n^s is n's own
downstream cost, announced in ``path_price`` (relays: the marginal cost of carrying s — the same
expression for their fixed next hop, or 0 for the hop when it already carries another session,
since its power does not depend on the load; plus the next hop's D; destinations 0). The source switches
only if the best candidate is at least ``hysteresis`` cheaper, at most once per
``switch_period`` iterations, staggered by node index so sources do not switch together.

Motion (if the node optimizes its location): a projected gradient step on the Lagrangian with the
P3 gradient blocks, ∇_{π_i}L = −Σ_l λ_l·∇_{π_i}θ_l, where

* l with tx(l) = i: ∇θ_l = p_i·G_l·∇ln G_{i,rx};
* l with rx(l) = i: ∇θ_l = p_tx·G_l·∇ln G_{tx,i} − γ·Σ_j ζ·p_j·G_{j,i}·∇ln G_{j,i};
* l that i only interferes with: ∇θ_l = −γ·ζ·p_i·G_{i,rx(l)}·∇ln G_{i,rx(l)}

(``log_gain_gradient``, positions and powers of the neighbors from their messages). The gradient
is divided by the node's own price-weighted power Σ λ_l·G_l·p_tx (a relative gradient in 1/m);
the step is min(v_max·Δt, ``motion_gain``·|g|), then projected on the flight box (1 m margin,
altitude limits) and pushed out of the minimum separation from the neighbors.
"""

from __future__ import annotations

import numpy as np

from decomposition.roles import NodeRole
from decomposition.solvers.base import (
    NO_PRICE,
    SLOT_WIDTH,
    GuardedSolver,
    MessageLayout,
    NodeInputs,
    NodeSolution,
)
from swarm_env.radio.pathloss import log_gain_gradient
from swarm_env.radio.sinr import channel_leakage_matrix
from swarm_env.scenario import Scenario

# cap on λ_l·G_l = 1 + interference price: the dual iteration diverges when ρ(DF) ≥ 1 (γ infeasible)
DUAL_CAP = 1e6


class MinPowerSolver(GuardedSolver):
    """One node's min-power program (module docstring: power, dual prices, routing, motion)."""

    def __init__(self, layout: MessageLayout, scenario: Scenario, role: NodeRole, *, min_sinr_db: float,
                 optimizes_routing: bool = False, optimizes_motion: bool = False, hysteresis: float = 0.05,
                 switch_period: int = 5, motion_gain: float = 1.0) -> None:
        super().__init__(layout)
        self.role = role
        self.gamma = 10.0 ** (min_sinr_db / 10.0)
        ch = scenario.channel
        self.channel_params = ch
        self.zeta = channel_leakage_matrix(ch.num_channels, ch.adjacent_channel_leakage)
        self.optimizes_power = role.optimizes_power
        self.optimizes_routing = optimizes_routing and bool(role.next_hop_candidates)
        self.optimizes_motion = optimizes_motion and role.optimizes_location
        self.hysteresis = float(hysteresis)
        self.switch_period = max(int(switch_period), 1)
        self.motion_gain = float(motion_gain)
        margin = 1.0
        self.box_lo = np.asarray(scenario.bounds.min_m, dtype=float) + margin
        self.box_hi = np.asarray(scenario.bounds.max_m, dtype=float) - margin
        self.box_lo[2] = max(self.box_lo[2], 1.0)
        self.box_hi[2] = min(self.box_hi[2], 6.0)
        self.min_separation = float(scenario.flight.min_separation_m)
        self.out_lambda: dict[int, float] = {}  # receiver -> λ of the link to it
        self.last_switch = -10**9

    # -- prices ----------------------------------------------------------------------------------
    def _interference_price(self, inputs: NodeInputs) -> float:
        """Σ_k μ_k·ζ(c_i, c_k)·G_{i,rx(k)} over the links the node's neighbors receive and it does not send."""
        total = 0.0
        for sender, msg in inputs.inbox.items():
            gain = inputs.neighbor_gain.get(sender)
            if gain is None:
                continue
            for tx, ch, _lam, _psi, mu, *_ in self.layout.slots(msg):
                if tx >= 0 and int(tx) != inputs.index:
                    total += mu * self.zeta[inputs.channel, int(ch)] * gain
        return total

    def _power_and_duals(self, inputs: NodeInputs, price: float) -> float:
        """Foschini–Miljanic step and the LP dual of the binding out-link (module docstring)."""
        p = inputs.tx_power_w
        self.out_lambda = {}
        if not inputs.out_links:
            return p
        need = [self.gamma * p / max(link.sinr, 1e-300) for link in inputs.out_links]
        binding = int(np.argmax(need))
        new_p = float(np.clip(need[binding], inputs.p_min_w, inputs.p_max_w)) if self.optimizes_power else p
        for k, link in enumerate(inputs.out_links):
            slack = new_p <= inputs.p_min_w and need[k] < inputs.p_min_w
            lam = 0.0 if (k != binding or slack) else min(1.0 + price, DUAL_CAP) / link.gain
            self.out_lambda[link.rx] = lam
        return new_p

    # -- routing ---------------------------------------------------------------------------------
    def _hop_cost(self, inputs: NodeInputs, n: int, price: float) -> float | None:
        """p_req(i→n)·(1 + interference price), from n's measured received power; None if n is unheard."""
        msg = inputs.inbox.get(n)
        gain = inputs.neighbor_gain.get(n)
        if msg is None or gain is None or gain <= 0.0:
            return None
        received = float(msg[self.layout.received][inputs.channel])
        transmitting = bool(inputs.out_links)
        excl = received - (gain * inputs.tx_power_w if transmitting else 0.0)
        excl = max(excl, inputs.noise_w)
        return self.gamma * excl / gain * (1.0 + price)

    def _downstream(self, inputs: NodeInputs, n: int, s: int) -> float | None:
        msg = inputs.inbox.get(n)
        if msg is None:
            return None
        d = float(msg[self.layout.path_price][s])
        return None if d < 0.0 else d

    def _route(self, inputs: NodeInputs, price: float) -> tuple[dict[int, int], np.ndarray]:
        """Next hops (with hysteresis) and the downstream costs D_i^s this node announces."""
        hops = dict(inputs.next_hop)
        for s, nh in self.role.fixed_next_hop.items():
            hops.setdefault(s, nh)
        announce = np.full(self.layout.num_sessions, NO_PRICE)
        for s in inputs.destination_of:
            announce[s] = 0.0
        may_switch = self.optimizes_routing and (inputs.step + inputs.index) % self.switch_period == 0
        for s, candidates in self.role.next_hop_candidates.items():
            costs = {}
            for n in candidates:
                hop = self._hop_cost(inputs, n, price)
                down = self._downstream(inputs, n, s)
                if hop is not None and down is not None:
                    costs[n] = hop + down
            if not costs:
                continue
            current = hops.get(s)
            best = min(costs, key=costs.__getitem__)
            if may_switch and (current not in costs or costs[best] < (1.0 - self.hysteresis) * costs[current]):
                hops[s] = best
            if hops.get(s) in costs:
                announce[s] = costs[hops[s]]
        carried = set(inputs.next_hop)
        for s, nh in hops.items():
            if s in self.role.next_hop_candidates:
                continue
            hop = self._hop_cost(inputs, nh, price)
            down = self._downstream(inputs, nh, s)
            if hop is not None and down is not None:
                shared = bool(carried - {s})  # the hop is paid for by another session already
                announce[s] = (0.0 if shared else hop) + down
        chosen = {s: nh for s, nh in hops.items() if s in inputs.next_hop or s in self.role.next_hop_candidates}
        return chosen, announce

    # -- motion ----------------------------------------------------------------------------------
    def _motion(self, inputs: NodeInputs) -> np.ndarray | None:
        """Projected, speed-limited gradient step on the Lagrangian (module docstring)."""
        if not self.optimizes_motion:
            return None
        me = inputs.index
        heard = sorted(j for j in inputs.inbox if j in inputs.neighbor_gain)
        if not heard:
            return inputs.position_m.copy()
        pos = np.vstack([inputs.position_m] + [inputs.inbox[j][self.layout.position] for j in heard])
        dlog = log_gain_gradient(pos, self.channel_params)  # [a, b]: ∇_{π_a} ln G(π_a, π_b)
        col = {j: k + 1 for k, j in enumerate(heard)}
        power = {j: float(inputs.inbox[j][self.layout.power]) for j in heard}
        chan = {j: int(inputs.inbox[j][self.layout.channel]) for j in heard}
        grad = np.zeros(3)
        scale = 0.0
        for link in inputs.out_links:  # θ of my own links
            lam = self.out_lambda.get(link.rx, 0.0)
            if link.rx in col:
                grad -= lam * inputs.tx_power_w * link.gain * dlog[0, col[link.rx]]
                scale += lam * link.gain * inputs.tx_power_w
        for link in inputs.in_links:  # θ of the links I receive
            lam = float(inputs.inbox[link.tx][self.layout.out_price].max()) if link.tx in inputs.inbox else 0.0
            if lam <= 0.0 or link.tx not in col:
                continue
            g = power[link.tx] * link.gain * dlog[0, col[link.tx]]  # ∇_{π_rx} ln G_{tx,rx} = dlog[rx, tx]
            for j in heard:
                if j == link.tx or power[j] <= 0.0:
                    continue
                z = self.zeta[link.channel, chan[j]]
                g -= self.gamma * z * power[j] * inputs.neighbor_gain[j] * dlog[0, col[j]]
            grad -= lam * g
            scale += lam * link.gain * power[link.tx]
        if inputs.out_links:  # θ of the links I interfere with
            for sender in heard:
                gain = inputs.neighbor_gain[sender]
                for tx, ch, _lam, mu, *_ in self.layout.slots(inputs.inbox[sender]):
                    if tx < 0 or int(tx) == me:
                        continue
                    z = self.zeta[inputs.channel, int(ch)]
                    # −λ_k·∇θ_k = −λ_k·(−γ·ζ·p_i·G·∇ln G) = μ_k·ζ·p_i·G·∇ln G
                    grad += mu * z * inputs.tx_power_w * gain * dlog[0, col[sender]]
        if scale <= 0.0:
            return inputs.position_m.copy()
        g_rel = grad / scale
        norm = float(np.linalg.norm(g_rel))
        target = inputs.position_m.copy()
        if norm > 0.0:
            step = min(inputs.max_speed_mps * inputs.period_s, self.motion_gain * norm)
            target = target - step * g_rel / norm
        target = np.clip(target, self.box_lo, self.box_hi)
        for j in heard:  # sequential push-apart from neighbors closer than the separation
            d = target - pos[col[j]]
            dist = float(np.linalg.norm(d))
            if dist < self.min_separation:
                direction = d / dist if dist > 0 else np.array([0.0, 0.0, 1.0])
                target = pos[col[j]] + self.min_separation * direction
        return np.clip(target, self.box_lo, self.box_hi)

    def _update(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        price = self._interference_price(inputs)
        power = self._power_and_duals(inputs, price)
        hops, announce = self._route(inputs, price)
        setpoint = self._motion(inputs)
        msg = self.layout.empty()
        msg[self.layout.position] = inputs.position_m
        msg[self.layout.power] = power if inputs.out_links else 0.0  # 0: not transmitting
        msg[self.layout.channel] = inputs.channel
        msg[self.layout.path_price] = announce
        out_price = np.full(self.layout.num_sessions, NO_PRICE)
        for link in inputs.out_links:
            for s in link.sessions:
                out_price[s] = self.out_lambda.get(link.rx, 0.0)
        msg[self.layout.out_price] = out_price
        msg[self.layout.received] = inputs.received_power_w
        slots = np.zeros((self.layout.num_sessions, SLOT_WIDTH))
        slots[:, 0] = -1.0
        for k, link in enumerate(inputs.in_links[: self.layout.num_sessions]):
            tx_msg = inputs.inbox.get(link.tx)
            lam = 0.0
            if tx_msg is not None:
                prices = [float(tx_msg[self.layout.out_price][s]) for s in link.sessions]
                lam = max([p for p in prices if p >= 0.0], default=0.0)
            mu = self.gamma * lam
            slots[k] = (link.tx, link.channel, lam, mu, mu, 0.0, 0.0)
        msg[self.layout.slots_start:self.layout.size] = slots.ravel()
        rates = dict(inputs.source_rate_bps)
        return NodeSolution(power_w=power, rates_bps=rates, next_hop=hops, position_setpoint_m=setpoint), msg
