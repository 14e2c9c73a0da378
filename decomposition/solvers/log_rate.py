"""Joint congestion and power control for max Σ U(r_s) with fixed routes and positions (MATH.md §4).

Every node runs the same program; which parts are active follows from its role and its links.

Two dynamics. ``dynamics="scale"`` (the default with model prices and log utility, what the
harness and the benchmark run): the SCALE-tracking primal-dual of `decomposition.solvers.scale_dynamics`
— prices on the SCALE surrogate around a slowly moving per-link anchor, the price ceiling 1/r_min,
a normalised, extrapolated gradient step on the log-power, hop-damped source rates, and the path
price from the ACK feedback when the data plane stamps prices (``NodeInputs.ack_path_price``). It
reaches 1 % of the centralized optimum on 100- and 1 000-node swarms where the relaxed dynamics
diverge. ``dynamics="relaxed"`` (backlog prices, and the env's model-price programs, whose path prices
travel hop by hop): the updates below, as measured in the controller comparisons.

Receiver part (per incoming link l, with c_l from the measured SINR by ``shannon_capacity_bps``):

* congestion price, multiplicative (scale-free) form: λ_l ← λ_l·exp(a·clip(load_l/c_l − 1, −1, 1)),
  started at λ_l = 1/(H·c_l) with H the hop count hint (so that the first rates are ≈ c_l/H... ≤ c);
* floor: λ_l ≥ ε/(H·c_l), ε = ``price_floor`` (a non-bottleneck link's price stays within a factor
  1/ε of its starting value, so it recovers in ln(1/ε)/a iterations when the link becomes a
  bottleneck — e.g. after its transmitter lowered its power — at the cost of a rate bias ≈ ε per link);
* power weight ψ_l = λ_l·∂c_l/∂ln SINR_l = λ_l·SINR_l·dc/dSINR (``capacity_sinr_derivative``; this
  is (W/ln 2)·λ_l·α_l with the SCALE weight α_l = SINR/(Γ + SINR), and 0 where the capacity is capped);
* interference price m_l = ψ_l / I_l, I_l the noise plus interference the link sees;
* broadcast (tx(l), c_l, λ_l, ψ_l, m_l) in an in-link slot.

Transmitter part (node i with outgoing links, if it optimizes its power): with the ψ of its own
links and the interference prices of the other links its neighbors receive,

    p̂_i = Σ_{l: tx(l)=i} ψ_l / Σ_{l: tx(l)≠i} m_l·ζ(c_i, c_l)·G_{i,rx(l)}

(the stationarity condition ∂L/∂y_i = Σ_{own} ψ_l − p_i·Σ m_l F_{l,i} = 0 in y = ln p), and a relaxed
step y ← y + γ_i·(ln p̂ − y), projected on [ln p_min, ln p_max]. Step safeguard and acceleration
(local, sign-based, as in Rprop): γ_i grows by ``step_grow`` while the direction of ln p̂ − y stays
the same (up to ``power_step_max``; this crosses the nearly flat common-scaling direction of §6 in
a few dozen iterations instead of thousands) and shrinks by ``step_shrink`` when it flips (down to
``power_step_min``; this damps the fight of co-channel transmitters at a shared receiver). One
step changes p by at most ``max_power_ratio`` (0.5 dB by default).

Source part (session s sourced here): the path price q_s = λ_{(i, nh)} + q_{nh}^s from the next
hop's slot and path_price field, and r_s = clip(w_s/q_s, r_min, r_max) (the maximizer of
w_s·log r − r·q_s), optionally approached in log-rate steps: ln r ← ln r + β·(ln r̂ − ln r),
β = ``rate_smoothing`` (1: the exact maximizer). A relay or source forwards
q_i^s = λ_{(i, nh)} + q_{nh}^s in ``path_price``.
Destinations announce 0. Prices travel one hop per iteration, so q_s at the source lags by the
route length.

Backlog prices (``prices="backlog"``, what the SwarmControl policy runs on the env). The dual update
λ_l ← [λ_l + α·(load_l − c_l)]⁺ is, up to the scale α, the queue recursion Q ← [Q + (load − c)·Δt]⁺
of the link's transmitter, with the link's *true* capacity c — the MAC's time sharing, collisions
and the GMSK cliff included, which no closed-form c_l(SINR) captures. So in this mode a node does
not integrate a modelled load − c but reads its measured backlog (LUT_L4) and prices its radio —
one radio serves all its outgoing links in turn — by its queueing delay λ_i = Σ_s Q_i^s /
max(Σ_s f_i^s, f_0) − d_i (seconds; f the rate it sent on, f_0 = 1 kbit/s; d_i the least delay it
has seen, the bits in flight, as FAST TCP's base RTT), the same for every session it carries (a
FIFO's delay), publishes it in ``out_price``, and sources set r_s = w_s·B/q_s with q_s the
path's summed delay and B = ``backlog_target_bits`` (two packets): each session keeps about B bits
queued along its path, the FAST-TCP equilibrium, which is proportionally fair (max Σ w_s log r_s).
Where no queue builds (q_s = 0) the source grows by ``rate_growth`` per period. The receiver uses the
transmitter's λ_l for ψ_l and m_l exactly as above, so power control, routing and motion see the
prices of the real bottlenecks. One guard keeps power control off the GMSK cliff: a transmitter does
not go below the power at which its own link's interference-free SNR, γ_floor·N/G (its noise N as the
receiver's, reciprocity for G), drops under γ_floor = ``snr_floor_db`` (13 dB by default, the 1 %
packet-error point of 1024-byte GMSK packets plus a margin): below it the link would die even alone.

Collision prices (backlog mode, ``collision_prices=True``). Under random access a transmitter j
that would drown link l's packets (ζ·G_{j,rx(l)}·p_j above what l tolerates) costs l the fraction
a_j of its airtime: in the Lagrangian λ_l·(c_l·Π_j(1 − a_j·k_jl) − load_l) the shadow price of a_j is
≈ λ_l·g_l, i.e. λ_l·a_l per unit of j's airtime in delay units, a_l = min(1, load_l/R_b). So every
receiver publishes per in-link T_l = S_l/γ_c − N (γ_c the 50 % packet-error SINR) and w_l = λ_l·a_l,
and every transmitter adds e_j = Σ_{l: it drowns l} w_l to the path price of the sessions it sends:
a session pays for the losses its airtime causes to others, not only for its own queues, which is
what keeps a heavy session from starving a light one it collides with (without it, the allocation
is the selfish one: each session's own links look fine).

``max_sum_rate`` (``utility="linear"``) uses the same program with U(r) = r: prices start at
1/H (marginal utility 1 per bit/s) and the source takes a multiplicative step toward the
stationarity condition q_s = w_s, r_s ← clip(r_s·exp(b·clip(1 − q_s/w_s, −1, 1))), b = ``rate_gain``.
Without strict concavity this primal-dual iteration does not settle: on Scenario 3 (whose optimum
switches one session off) it oscillates; a proximal or averaged variant is still to be done.
"""

from __future__ import annotations

import math

import numpy as np

from decomposition.solvers import scale_dynamics as sd
from decomposition.solvers.base import (
    NO_PRICE,
    SLOT_WIDTH,
    GuardedSolver,
    MessageLayout,
    NodeInputs,
    NodeSolution,
)
from swarm_env.radio.capacity import capacity_sinr_derivative, fit_gap, shannon_capacity_bps
from swarm_env.radio.gmsk import sinr_for_packet_error_rate
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.sinr import channel_leakage_matrix

LAMBDA_FLOOR = 1e-15  # 1/(bit/s): far below any price that matters (1/R_b ≈ 4e-6)
LAMBDA_CEIL = 1e6  # keeps m_l = ψ_l/I_l within float32 when a link's capacity collapses
PRICE_MODES = ("model", "backlog")
DYNAMICS = ("scale", "relaxed")
DEFAULT_SNR_FLOOR_DB = 13.0  # 1 % PER of 1024-byte GMSK packets (11.7 dB) plus a margin
SERVICE_FLOOR_BPS = 1e3  # f_0: the service rate a backlog is divided by on a link that sent nothing
BASE_STEADY = 0.05  # a period is steady when the node's service moved by at most 5 %


class LogRateSolver(GuardedSolver):
    """One node's congestion/power/rate program (see the module docstring for each update)."""

    def __init__(self, layout: MessageLayout, channel: ChannelParams, *, optimizes_power: bool,
                 rate_sessions: tuple[int, ...], rate_limits_bps: dict[int, tuple[float, float]],
                 utility: str = "log", price_gain: float = 0.4, power_step: float = 0.05,
                 power_step_min: float = 0.01, power_step_max: float = 0.5, step_grow: float = 1.1,
                 step_shrink: float = 0.5, max_power_ratio: float = 1.12,
                 hop_hint: int = 3, weights: dict[int, float] | None = None,
                 rate_smoothing: float = 1.0, rate_gain: float = 0.1, price_floor: float = 1e-3,
                 prices: str = "model", backlog_target_bits: float = 2 * 8192.0, rate_growth: float = 1.25,
                 snr_floor_db: float | None = None, collision_prices: bool = True, dynamics: str | None = None,
                 anchor_smoothing: float = sd.ANCHOR_SMOOTHING, power_gain: float = sd.POWER_GAIN,
                 rate_hops_gain: float = sd.RATE_HOPS_GAIN, price_ceiling: float = sd.PRICE_CEILING,
                 extrapolation: float = sd.EXTRAPOLATION, price_catch_up: float = sd.PRICE_CATCH_UP,
                 session_min_rates_bps: tuple[float, ...] | None = None) -> None:
        super().__init__(layout)
        if dynamics is None:
            dynamics = "scale" if prices == "model" and utility == "log" else "relaxed"
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics: got {dynamics!r}; allowed: {', '.join(DYNAMICS)}")
        if dynamics == "scale" and (prices != "model" or utility != "log"):
            raise ValueError(f"dynamics: 'scale' needs prices 'model' and utility 'log'; got prices {prices!r}, "
                             f"utility {utility!r}")
        for name, value in (("anchor_smoothing", anchor_smoothing), ("power_gain", power_gain),
                            ("rate_hops_gain", rate_hops_gain), ("price_ceiling", price_ceiling)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: got {value!r}; allowed: a finite number > 0")
        self.dynamics = dynamics
        self.anchor_smoothing = float(anchor_smoothing)
        self.power_gain = float(power_gain)
        self.rate_hops_gain = float(rate_hops_gain)
        self.price_ceiling = float(price_ceiling)
        self.extrapolation = float(extrapolation)
        if not (isinstance(price_catch_up, (int, float)) and math.isfinite(price_catch_up) and price_catch_up >= 0.0):
            raise ValueError(f"price_catch_up: got {price_catch_up!r}; allowed: a finite number >= 0")
        self.price_catch_up = float(price_catch_up)
        self.session_min_rates = None if session_min_rates_bps is None else tuple(float(r) for r in
                                                                                  session_min_rates_bps)
        self.log_anchor: dict[int, float] = {}  # incoming link (by transmitter) -> ln z0_l (scale dynamics)
        self.previous_terms: tuple[float, float] | None = None  # (A, B) of the last power step (scale dynamics)
        self.params = channel
        self.gap = fit_gap(channel).gap_linear
        self.zeta = channel_leakage_matrix(channel.num_channels, channel.adjacent_channel_leakage)
        self.optimizes_power = optimizes_power
        self.rate_sessions = tuple(rate_sessions)
        self.rate_limits = dict(rate_limits_bps)
        self.utility = utility
        self.price_gain = float(price_gain)
        self.gamma = float(power_step)
        self.gamma_min = float(power_step_min)
        self.gamma_max = float(power_step_max)
        self.grow = float(step_grow)
        self.shrink = float(step_shrink)
        self.direction = 0.0  # sign of the last power step
        self.max_log_step = math.log(max_power_ratio)
        self.hop_hint = max(int(hop_hint), 1)
        self.rate_smoothing = float(rate_smoothing)
        self.rate_gain = float(rate_gain)
        self.price_floor = float(price_floor)
        self.weights = {s: 1.0 for s in rate_sessions} if weights is None else dict(weights)
        if prices not in PRICE_MODES:
            raise ValueError(f"prices: got {prices!r}; allowed: {', '.join(PRICE_MODES)}")
        if prices == "backlog" and utility != "log":
            raise ValueError(f"prices: 'backlog' needs utility 'log' (max_log_rate); got utility {utility!r}")
        if not backlog_target_bits > 0.0:
            raise ValueError(f"backlog_target_bits: got {backlog_target_bits!r}; allowed: > 0")
        if not rate_growth >= 1.0:
            raise ValueError(f"rate_growth: got {rate_growth!r}; allowed: >= 1")
        self.prices = prices
        self.backlog_target_bits = float(backlog_target_bits)
        self.rate_growth = float(rate_growth)
        if snr_floor_db is None:
            snr_floor_db = DEFAULT_SNR_FLOOR_DB if prices == "backlog" else None
        self.snr_floor = None if snr_floor_db is None else 10.0 ** (float(snr_floor_db) / 10.0)
        self.collision_prices = bool(collision_prices)
        self.kill_sinr = float(sinr_for_packet_error_rate(0.5, channel))
        self.base_delay: dict[int, float] = {}  # -1 -> least delay seen at this node's radio (backlog mode)
        self.last_backlog = 0.0  # the node's backlog (bits) and service (bit/s) last period, to tell
        self.last_served = 0.0  # a steady period from a transient
        self.lam: dict[int, float] = {}  # incoming link (by transmitter) -> λ_l
        self.path_price: dict[int, float] = {}  # session -> q_i^s

    # -- receiver --------------------------------------------------------------------------------
    def _receiver(self, inputs: NodeInputs) -> np.ndarray:
        """Update λ_l of every incoming link and fill the in-link slots (tx, c_l, λ_l, ψ_l, m_l)."""
        slots = np.zeros((self.layout.num_sessions, SLOT_WIDTH))
        slots[:, 0] = -1.0
        for k, link in enumerate(inputs.in_links[: self.layout.num_sessions]):
            if self.prices == "backlog":
                lam = self._backlog_price_of(inputs, link.tx, link.sessions)
                tolerated, weight = self._collision_terms(inputs, link, lam)
            elif self.dynamics == "scale":
                lam, slope = self._scale_price(link)
                tolerated, weight = 0.0, 0.0
            else:
                lam = self._model_price(link)
                tolerated, weight = 0.0, 0.0
            self.lam[link.tx] = lam
            if self.dynamics == "scale":
                psi = lam * slope
            else:
                psi = lam * link.sinr * float(capacity_sinr_derivative(link.sinr, self.gap, self.params))
            slots[k] = (link.tx, link.channel, lam, psi, psi / link.interference_w, tolerated, weight)
        return slots

    def _model_price(self, link) -> float:
        """λ_l ← λ_l·exp(a·clip(load/c − 1, −1, 1)) with c from the measured SINR, floored and capped."""
        cap = max(float(shannon_capacity_bps(link.sinr, self.gap, self.params)), 1e-3)
        lam = self.lam.get(link.tx)
        if lam is None:  # log utility: q ≈ H/c gives r ≈ c/H; linear utility: marginal utility 1 per bit/s
            lam = 1.0 / (self.hop_hint * cap) if self.utility == "log" else 1.0 / self.hop_hint
        else:
            lam *= math.exp(self.price_gain * min(max(link.load_bps / cap - 1.0, -1.0), 1.0))
        floor = self.price_floor / (self.hop_hint * cap) if self.utility == "log" else self.price_floor
        return min(max(lam, floor, LAMBDA_FLOOR), LAMBDA_CEIL)

    def _scale_price(self, link) -> tuple[float, float]:
        """(λ_l, ∂ĉ_l/∂ln SINR) on the SCALE surrogate around the link's slowly moving anchor
        (`scale_dynamics`); the price ceiling is 1/r_min of the link's sessions."""
        log_z = math.log(max(link.sinr, sd.TINY) / self.gap)
        log_z0 = self.log_anchor.get(link.tx)
        log_z0 = log_z if log_z0 is None else float(sd.anchor_update(log_z0, log_z, self.anchor_smoothing))
        self.log_anchor[link.tx] = log_z0
        alpha, beta = sd.scale_weights(log_z0)
        width, rb = self.params.capacity_bandwidth_hz, self.params.raw_bit_rate_bps
        cap = float(sd.surrogate_capacity(log_z, alpha, beta, width, rb))
        lam = self.lam.get(link.tx)
        if lam is None:
            lam = 1.0 / (self.hop_hint * cap)
        else:
            lam = float(sd.price_update(lam, link.load_bps, cap, self.price_gain, 0.0, math.inf,
                                        self.price_catch_up / (self.hop_hint * cap)))
        floors = [self.session_min_rates[s] for s in link.sessions if self.session_min_rates is not None
                  and 0 <= s < len(self.session_min_rates) and self.session_min_rates[s] > 0.0]
        ceiling = self.price_ceiling / min(floors) if floors else LAMBDA_CEIL
        floor = self.price_floor / (self.hop_hint * cap)
        lam = min(max(lam, floor, LAMBDA_FLOOR), ceiling, LAMBDA_CEIL)
        return lam, float(sd.surrogate_slope(alpha, cap, width, rb))

    def _collision_terms(self, inputs: NodeInputs, link, lam: float) -> tuple[float, float]:
        """(T_l, w_l) of an in-link: the interference one concurrent sender may add before its packets
        fail, S_l/γ_c − N (γ_c: the 50 % packet-error SINR), and its collision weight λ_l·a_l, a_l =
        min(1, load_l/R_b) the link's airtime: what one unit of another node's airtime costs it."""
        signal = link.sinr * link.interference_w
        tolerated = signal / self.kill_sinr - inputs.noise_w
        weight = lam * min(1.0, link.load_bps / self.params.raw_bit_rate_bps)
        return (tolerated, weight) if tolerated > 0.0 else (0.0, 0.0)

    def _collision_price(self, inputs: NodeInputs) -> float:
        """e_i = Σ w_l over the links whose receivers i's transmissions would drown (ζ·G·p_i > T_l):
        the shadow price of this node's airtime in the others' random-access losses (seconds)."""
        if not inputs.out_links or not inputs.tx_power_w > 0.0:
            return 0.0
        price = 0.0
        for receiver, msg in inputs.inbox.items():
            gain = inputs.neighbor_gain.get(receiver)
            if gain is None:
                continue
            for tx, ch, _lam, _psi, _m, tolerated, weight in self.layout.slots(msg):
                if tx < 0 or round(tx) == inputs.index or not (tolerated > 0.0 and weight > 0.0):
                    continue
                if self.zeta[inputs.channel, round(ch)] * gain * inputs.tx_power_w > tolerated:
                    price += float(weight)
        return min(price, LAMBDA_CEIL)

    def _backlog_price_of(self, inputs: NodeInputs, tx: int, sessions: tuple[int, ...]) -> float:
        """λ_l of the in-link from ``tx``: the queueing delay its transmitter published (0 if none)."""
        msg = inputs.inbox.get(tx)
        if msg is None:
            return 0.0
        published = np.asarray(msg[self.layout.out_price], dtype=float)
        values = [float(published[s]) for s in sessions if 0 <= s < len(published) and published[s] >= 0.0]
        return min(max(values), LAMBDA_CEIL) if values else 0.0

    def _own_backlog_prices(self, inputs: NodeInputs) -> dict[int, float]:
        """session -> λ of this node's radio: Σ Q / max(Σ f, f_0) − base over every session it sends (s).

        One radio serves all of a node's outgoing links in turn, so its queueing delay is one price,
        the same for every session it carries (a FIFO's delay): per-link delays would let a heavy session
        crowd a light one out of a shared relay (the light one's small service inflates its own delay)."""
        sessions = [s for link in inputs.out_links for s in link.sessions]
        if not sessions:
            return {}
        backlog = sum(max(float(inputs.queue_bits.get(s, 0.0)), 0.0) for s in sessions)
        served = sum(max(float(inputs.forwarded_bps.get(s, 0.0)), 0.0) for s in sessions)
        delay = backlog / max(served, SERVICE_FLOOR_BPS)
        # the base delay of bits in flight, as FAST TCP's baseRTT: the least delay seen while the node
        # forwarded steadily (its service within BASE_STEADY of the last period's, its queue not
        # draining). Where the inflow stops or jumps within a period the end-of-period backlog says
        # nothing about the bits in flight (down to a delay of 0), and a base taken there would price
        # the bits in flight for ever: sources would hold ~B bits in flight instead of B queued
        draining = backlog < self.last_backlog * (1.0 - 1e-9)
        steady = abs(served - self.last_served) <= BASE_STEADY * served
        self.last_backlog, self.last_served = backlog, served
        if served > SERVICE_FLOOR_BPS and steady and not draining:
            self.base_delay[-1] = min(self.base_delay.get(-1, delay), delay)
        lam = min(max(delay - self.base_delay.get(-1, 0.0), 0.0), LAMBDA_CEIL)
        return dict.fromkeys(sessions, lam)

    # -- transmitter -----------------------------------------------------------------------------
    def _power_terms(self, inputs: NodeInputs) -> tuple[float, float]:
        """(A, B): Σ ψ of the own links as their receivers sent them, Σ m·ζ·G over the other links heard."""
        own_psi = 0.0
        price = 0.0
        receivers = {link.rx for link in inputs.out_links}
        for sender, msg in inputs.inbox.items():
            gain = inputs.neighbor_gain.get(sender)
            if gain is None:
                continue
            slots = self.layout.slots(msg)
            used = slots[:, 0] >= 0
            mine = used & (np.rint(slots[:, 0]) == inputs.index)
            if sender in receivers:
                own_psi += float(np.sum(slots[mine, 3]))
            others = used & ~mine
            if others.any():
                leak = self.zeta[inputs.channel, np.rint(slots[others, 1]).astype(int)]
                price += float(np.sum(slots[others, 4] * leak)) * gain
        return float(own_psi), float(price)

    def _power(self, inputs: NodeInputs) -> float:
        """Power update of the configured dynamics (module docstring); the current power when idle."""
        p = inputs.tx_power_w
        if not (self.optimizes_power and inputs.out_links):
            return p
        own_psi, price = self._power_terms(inputs)
        if self.dynamics == "scale":
            return self._scale_power(inputs, own_psi, price)
        lo, hi = math.log(inputs.p_min_w), math.log(inputs.p_max_w)
        y = math.log(p)
        if own_psi <= 0.0 and price <= 0.0:
            target = y
        elif price <= 0.0:
            target = hi
        elif own_psi <= 0.0:
            target = lo
        else:
            target = math.log(own_psi / price)
        if self.snr_floor is not None:  # never below the power at which an own link dies even alone
            floors = [self.snr_floor * inputs.noise_w / link.gain for link in inputs.out_links if link.gain > 0.0]
            if floors:
                target = max(target, math.log(min(max(floors), inputs.p_max_w)))
        direction = float(np.sign(target - y))
        if direction != 0.0 and self.direction != 0.0:
            factor = self.grow if direction == self.direction else self.shrink
            self.gamma = float(np.clip(self.gamma * factor, self.gamma_min, self.gamma_max))
        self.direction = direction
        step = float(np.clip(self.gamma * (target - y), -self.max_log_step, self.max_log_step))
        return math.exp(float(np.clip(y + step, lo, hi)))

    def _scale_power(self, inputs: NodeInputs, own_psi: float, price: float) -> float:
        """Normalised gradient step on the surrogate Lagrangian with the delayed terms extrapolated."""
        previous = self.previous_terms
        self.previous_terms = (own_psi, price)
        if previous is not None:
            own_psi = float(sd.extrapolate(own_psi, previous[0], self.extrapolation))
            price = float(sd.extrapolate(price, previous[1], self.extrapolation))
        y = float(sd.power_step(math.log(inputs.tx_power_w), own_psi, price, self.power_gain,
                                math.log(inputs.p_min_w), math.log(inputs.p_max_w)))
        return math.exp(y)

    # -- path prices and sources -----------------------------------------------------------------
    def _path_prices(self, inputs: NodeInputs, own: dict[int, float]) -> np.ndarray:
        """q_i^s = λ_{(i,nh)} + q_nh^s from the next hop's message; 0 at destinations."""
        out = np.full(self.layout.num_sessions, NO_PRICE)
        for s in inputs.destination_of:
            out[s] = 0.0
        collisions = self._collision_price(inputs) if self.prices == "backlog" and self.collision_prices else 0.0
        for s, nh in inputs.next_hop.items():
            msg = inputs.inbox.get(nh)
            if msg is None:
                continue
            downstream = float(msg[self.layout.path_price][s])
            if self.prices == "backlog":
                if downstream >= 0.0 and s in own:
                    out[s] = own[s] + collisions + downstream
                continue
            slots = self.layout.slots(msg)
            mine = np.flatnonzero(np.rint(slots[:, 0]) == inputs.index)
            lam = float(slots[mine[-1], 2]) if mine.size else None
            if lam is None or downstream < 0.0:
                continue
            out[s] = lam + downstream
        return out

    def _rates(self, inputs: NodeInputs, path_price: np.ndarray) -> dict[int, float]:
        """r_s = clip(w_s/q_s) (log utility) or a multiplicative step toward q_s·r = 1 (linear utility)."""
        rates = {}
        for s in self.rate_sessions:
            lo, hi = self.rate_limits[s]
            current = inputs.source_rate_bps.get(s, lo)
            q = path_price[s]
            hops = self.hop_hint
            if self.dynamics == "scale" and s in inputs.ack_path_price:  # the data plane's in-band sum
                q, hops = float(inputs.ack_path_price[s]), int(inputs.ack_hops.get(s, self.hop_hint))
            if q < 0.0 or (q == 0.0 and self.prices != "backlog"):  # no price yet: keep the rate
                rates[s] = current
                continue
            if self.dynamics == "scale":
                damping = sd.hop_damping(hops, self.rate_hops_gain)
                rates[s] = float(sd.rate_update(current, q, self.weights[s], lo, hi, damping))
                continue
                rates[s] = current
                continue
            if self.prices == "backlog":
                now = math.log(float(np.clip(current, lo, hi)))
                if q > 0.0:
                    target = math.log(float(np.clip(self.weights[s] * self.backlog_target_bits / q, lo, hi)))
                else:
                    target = math.log(float(np.clip(current * self.rate_growth, lo, hi)))
                rates[s] = math.exp(now + self.rate_smoothing * (target - now))
            elif self.utility == "log":
                target = math.log(float(np.clip(self.weights[s] / q, lo, hi)))
                now = math.log(float(np.clip(current, lo, hi)))
                rates[s] = math.exp(now + self.rate_smoothing * (target - now))
            else:  # linear utility: marginal utility w_s against the path price, scale-free step
                step = self.rate_gain * min(max(1.0 - q / self.weights[s], -1.0), 1.0)
                rates[s] = float(np.clip(current * math.exp(step), lo, hi))
        return rates

    def _update(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        msg = self.layout.empty()
        msg[self.layout.position] = inputs.position_m
        slots = self._receiver(inputs)
        own = self._own_backlog_prices(inputs) if self.prices == "backlog" else {}
        path_price = self._path_prices(inputs, own)
        rates = self._rates(inputs, path_price)
        power = self._power(inputs)
        msg[self.layout.power] = power if inputs.out_links else 0.0  # 0: not transmitting
        msg[self.layout.channel] = inputs.channel
        msg[self.layout.path_price] = path_price
        for s, lam in own.items():  # backlog prices only
            msg[self.layout.out_price][s] = lam
        msg[self.layout.received] = inputs.received_power_w
        msg[self.layout.slots_start:self.layout.size] = slots.ravel()
        solution = NodeSolution(power_w=power, rates_bps=rates, next_hop=dict(inputs.next_hop))
        return solution, msg
