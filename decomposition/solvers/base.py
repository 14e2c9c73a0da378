"""The per-node interface of the distributed node programs: what a node knows, decides and says.

A node program sees one :class:`NodeInputs` per control iteration — only its own register plane
(its power, position, sub-channel, the noise and interference its radio measures, the SINR, gain and
traffic of its own incoming and outgoing links, its gains to the neighbors it hears, its session
rates and next hops, its hardware limits) plus the newest message each neighbor sent it. It returns
a :class:`NodeSolution` and one outgoing message vector of a fixed length.

Message layout (:class:`MessageLayout`, S sessions, K sub-channels; all float32 on the air):

    ======================  =======  ==================================================================
    field                   width    meaning
    ======================  =======  ==================================================================
    position                3        the sender's position π_i (m)
    power                   1        the sender's transmit power p_i (W); 0 when it has no active link
    channel                 1        the sender's sub-channel c_i
    path_price[s]           S        downstream price of session s from the sender to its destination:
                                     q_i^s = Σ_{l from i to dst_s} λ_l (rate problems), or the
                                     downstream price-weighted power cost D_i^s (min-power); NaN-free,
                                     0 at the destination, ``NO_PRICE`` where i does not forward s
    out_price[s]            S        the price the sender computed for its own outgoing link of session
                                     s (min-power: the LP dual λ_l of that link), for its receiver
    received[c]             K        total power the sender's radio measures on sub-channel c,
                                     N + Σ_j ζ(c_j, c)·G_{j,i}·p_j (W)
    in_link[k]              7·S      one slot per incoming link l (rx = sender): (tx(l), c_l, λ_l, ψ_l,
                                     m_l, T_l, w_l) — the link's transmitter, its sub-channel, its
                                     congestion or SINR price, its power weight ψ_l, its interference
                                     price m_l = ψ_l / I_l, the interference power T_l (W) one
                                     concurrent transmitter may add before the link's packets fail,
                                     and the link's collision weight w_l (backlog prices; 0 unused);
                                     tx = −1 marks an empty slot
    ======================  =======  ==================================================================

A node never has more than S incoming links (one per session at most, single-path routing), so S
slots always suffice.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

NO_PRICE = -1.0  # path_price / out_price entry of a node that does not carry that session
SLOT_WIDTH = 7  # (tx, channel, lambda, psi, m, tolerated interference, collision weight)


@dataclass(frozen=True)
class MessageLayout:
    """Offsets of the fields of a node message for ``num_sessions`` sessions and ``num_channels`` channels."""

    num_sessions: int
    num_channels: int

    @property
    def position(self) -> slice:
        return slice(0, 3)

    @property
    def power(self) -> int:
        return 3

    @property
    def channel(self) -> int:
        return 4

    @property
    def path_price(self) -> slice:
        return slice(5, 5 + self.num_sessions)

    @property
    def out_price(self) -> slice:
        start = 5 + self.num_sessions
        return slice(start, start + self.num_sessions)

    @property
    def received(self) -> slice:
        start = 5 + 2 * self.num_sessions
        return slice(start, start + self.num_channels)

    @property
    def slots_start(self) -> int:
        return 5 + 2 * self.num_sessions + self.num_channels

    @property
    def size(self) -> int:
        """MESSAGE_SIZE of this layout: 5 + 2·S + K + 7·S floats."""
        return self.slots_start + SLOT_WIDTH * self.num_sessions

    def empty(self) -> np.ndarray:
        """A message with no information: prices ``NO_PRICE``, empty slots."""
        msg = np.zeros(self.size)
        msg[self.path_price] = NO_PRICE
        msg[self.out_price] = NO_PRICE
        for k in range(self.num_sessions):
            msg[self.slots_start + SLOT_WIDTH * k] = -1.0
        return msg

    def slots(self, message: np.ndarray) -> np.ndarray:
        """(S, 5) view of the incoming-link slots of ``message``."""
        return np.asarray(message)[self.slots_start:self.size].reshape(self.num_sessions, SLOT_WIDTH)


def message_size(num_sessions: int, num_channels: int) -> int:
    """MESSAGE_SIZE for a network of ``num_sessions`` sessions and ``num_channels`` sub-channels."""
    return MessageLayout(num_sessions, num_channels).size


@dataclass(frozen=True)
class InLink:
    """A link whose receiver is this node, as its radio measures it."""

    tx: int  # transmitter index
    channel: int  # the link's sub-channel (the transmitter's)
    gain: float  # direct gain G_{tx, self} (measured from the pilot)
    sinr: float  # measured SINR
    interference_w: float  # I_l = N + Σ_j F_lj·p_j, noise plus interference the link sees (W)
    load_bps: float  # measured traffic arriving on the link, Σ_s R_ls·r_s
    sessions: tuple[int, ...]  # sessions that use the link


@dataclass(frozen=True)
class OutLink:
    """A link whose transmitter is this node, as the receiver's feedback reports it."""

    rx: int
    gain: float  # G_{self, rx}
    sinr: float  # SINR at rx (ACK feedback)
    load_bps: float
    sessions: tuple[int, ...]


@dataclass(frozen=True)
class NodeInputs:
    """Everything one node knows at one iteration — nothing else reaches its solver."""

    index: int
    step: int
    tx_power_w: float
    p_min_w: float
    p_max_w: float
    position_m: np.ndarray  # (3,)
    channel: int
    noise_w: float  # MSR.noise
    received_power_w: np.ndarray  # (K,) MSR.intf per sub-channel: N + Σ_j ζ(c_j, c)·G_{j,self}·p_j
    in_links: tuple[InLink, ...]
    out_links: tuple[OutLink, ...]
    neighbor_gain: Mapping[int, float]  # G_{self, j} = G_{j, self} for the neighbors it hears (reciprocity)
    next_hop: Mapping[int, int]  # session -> current next hop (sessions this node forwards or sources)
    source_rate_bps: Mapping[int, float]  # session -> current rate (sessions this node sources)
    destination_of: tuple[int, ...] = ()  # sessions that end at this node
    max_speed_mps: float = 1.0
    period_s: float = 1.0
    inbox: Mapping[int, np.ndarray] = field(default_factory=dict)  # sender -> newest message
    # LUT_L4 measurements of the node's own data plane (sessions it forwards or sources): backlog in
    # bits and the rate it sent on in the last period. Only the backlog-price programs read them.
    queue_bits: Mapping[int, float] = field(default_factory=dict)
    forwarded_bps: Mapping[int, float] = field(default_factory=dict)
    # LUT_L4 transport feedback of the sessions it sources: the path price its ACKs carry back (the sum of
    # the link prices the receivers stamped into the data packets one period ago, as REM/ECN marks) and
    # the path's hop count. Empty where the data plane does not stamp prices (then path_price messages).
    ack_path_price: Mapping[int, float] = field(default_factory=dict)
    ack_hops: Mapping[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class NodeSolution:
    """A node's decisions for the next period. Never NaN: a failed solve keeps the last values."""

    power_w: float
    rates_bps: Mapping[int, float] = field(default_factory=dict)  # sessions it sources
    next_hop: Mapping[int, int] = field(default_factory=dict)
    position_setpoint_m: np.ndarray | None = None  # only when the node optimizes its location
    status: str = "ok"
    failed: bool = False


@runtime_checkable
class NodeSolver(Protocol):
    """One node's program: ``step`` maps what the node knows to its decisions and its broadcast."""

    layout: MessageLayout

    def step(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        """Return the node's decisions and its outgoing message (length ``layout.size``)."""
        ...


def finite_or(value: float, fallback: float) -> float:
    """``value`` when it is a finite number, else ``fallback`` (the NaN guard of every update)."""
    v = float(value)
    return v if np.isfinite(v) else float(fallback)


class GuardedSolver:
    """Common failure handling: an update that raises or produces a non-finite number is discarded.

    Subclasses implement ``_update(inputs) -> (solution, message)``. ``step`` runs it; on an
    exception or a NaN/inf anywhere in the result it returns the last good solution (the node's
    current power, rates and next hops on the first iteration) with ``failed=True`` and the reason,
    and re-sends the last good message. The subclass's own state is restored from a snapshot, so a
    failed iteration leaves no trace.
    """

    layout: MessageLayout

    def __init__(self, layout: MessageLayout) -> None:
        self.layout = layout
        self._last_solution: NodeSolution | None = None
        self._last_message: np.ndarray = layout.empty()

    def _update(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:  # pragma: no cover - abstract
        raise TypeError(f"{type(self).__name__} must define _update")

    def _snapshot(self) -> dict:
        return {k: (v.copy() if isinstance(v, (np.ndarray, dict, list)) else v) for k, v in vars(self).items()
                if not k.startswith("_last")}

    def step(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        saved = self._snapshot()
        try:
            solution, message = self._update(inputs)
            message = np.asarray(message, dtype=float)
            numbers = [solution.power_w, *solution.rates_bps.values()]
            if solution.position_setpoint_m is not None:
                numbers.extend(np.asarray(solution.position_setpoint_m, dtype=float).ravel())
            if message.shape != (self.layout.size,):
                raise ValueError(f"message has shape {message.shape}, expected ({self.layout.size},)")
            if not (np.all(np.isfinite(numbers)) and np.all(np.isfinite(message))):
                raise FloatingPointError("non-finite value in the node update")
        except Exception as exc:  # any solver error becomes a reported failure
            vars(self).update(saved)
            last = self._last_solution or NodeSolution(
                power_w=finite_or(inputs.tx_power_w, inputs.p_min_w),
                rates_bps={s: finite_or(r, 0.0) for s, r in inputs.source_rate_bps.items()},
                next_hop=dict(inputs.next_hop),
                position_setpoint_m=None,
            )
            failed = NodeSolution(last.power_w, dict(last.rates_bps), dict(last.next_hop), last.position_setpoint_m,
                                  status=f"failed: {type(exc).__name__}: {exc}", failed=True)
            return failed, self._last_message.copy()
        self._last_solution = solution
        self._last_message = message.copy()
        return solution, message
