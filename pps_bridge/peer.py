"""Peer messaging between drones over UDP: the message channel (the paper's ``MSG.lambda`` exchange).

Every packet is authenticated with the swarm key (HMAC-SHA256) and carries the sender's index, a
sequence number, the sender's clock and the control period it belongs to::

    magic "SCPM" | version u8 | sender u16 | seq u64 | time_s f64 | period i32 | count u16
    | count × float32 payload | HMAC-SHA256 (32 bytes) over everything before it

Magic "SCPB" marks a position beacon (payload: position and velocity, world frame, plus the physics
step in lockstep runs; the on-board separation filter's input), sent often but only to the neighbors
near enough to need it; it shares the sender's sequence numbers and every check.

Receivers drop, count and never raise on: malformed packets (size, magic, version, count,
non-finite payload), unknown senders (not in the swarm or ourselves), forged packets (bad HMAC),
replays (a sequence number already seen or older than a 64-packet window) and stale packets (sender
clock farther than ``max_skew_s`` from ours). Each authenticated packet is also a beacon: the
sender becomes a discovered neighbor, with its address and the time it was last heard.

``loss_prob`` drops outgoing copies at random (seeded), for fault tests of the 30 % kind.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import select
import socket
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pps_bridge.errors import bridge_error

MAGIC = b"SCPM"
BEACON_MAGIC = b"SCPB"  # the same packet, a position beacon (the on-board separation filter's input)
KINDS = {MAGIC: "message", BEACON_MAGIC: "beacon"}
VERSION = 1
_HEADER = struct.Struct("!4sBHQdiH")
_MAC_BYTES = 32
REPLAY_WINDOW = 64
MAX_FLOATS = 4096


@dataclass(frozen=True)
class PeerMessage:
    """One authenticated message: who sent it, for which period, and the float vector."""

    sender: int
    seq: int
    time_s: float
    period: int
    values: np.ndarray
    received_s: float
    kind: str = "message"  # or "beacon": position (3) and velocity (3), world frame


@dataclass
class PeerCounters:
    """What the receiver dropped, by reason, and what it accepted and sent."""

    accepted: int = 0
    malformed: int = 0
    unknown: int = 0
    forged: int = 0
    replayed: int = 0
    stale: int = 0
    sent: int = 0
    lost_injected: int = 0

    @property
    def dropped(self) -> int:
        return self.malformed + self.unknown + self.forged + self.replayed + self.stale


class PeerCodec:
    """Encode and authenticate packets for one node; check incoming ones (no sockets here)."""

    def __init__(self, swarm_key: bytes, node_index: int, num_nodes: int, max_skew_s: float = 2.0,
                 clock: Callable[[], float] = time.time) -> None:
        if not isinstance(swarm_key, (bytes, bytearray)) or len(swarm_key) < 16:
            raise bridge_error("swarm_key", "<hidden>", "bytes, at least 16 of them (32 random bytes recommended)")
        if not (isinstance(num_nodes, int) and num_nodes >= 1 and 0 <= node_index < num_nodes):
            raise bridge_error("node_index", node_index, f"an integer in [0, {num_nodes - 1}]")
        if not max_skew_s > 0:
            raise bridge_error("max_skew_s", max_skew_s, "a number > 0 (seconds)")
        self._key = bytes(swarm_key)
        self.node_index = node_index
        self.num_nodes = num_nodes
        self.max_skew_s = float(max_skew_s)
        self.clock = clock
        self._seq = 0
        self._highest: dict[int, int] = {}
        self._window: dict[int, int] = {}  # bit b set: highest - b was seen
        self.counters = PeerCounters()

    def encode(self, period: int, values: np.ndarray, kind: str = "message") -> bytes:
        magic = {v: k for k, v in KINDS.items()}.get(kind)
        if magic is None:
            raise bridge_error("peer packet kind", kind, tuple(KINDS.values()))
        payload = np.asarray(values, dtype=">f4").ravel()
        if payload.size > MAX_FLOATS or not np.isfinite(payload).all():
            raise bridge_error("message", f"{payload.size} floats", f"at most {MAX_FLOATS} finite floats")
        self._seq += 1
        body = _HEADER.pack(magic, VERSION, self.node_index, self._seq, self.clock(), int(period),
                            payload.size) + payload.tobytes()
        return body + hmac.new(self._key, body, hashlib.sha256).digest()

    def decode(self, packet: bytes) -> PeerMessage | None:
        """The message if the packet is well-formed, authentic, fresh and new; else None (counted)."""
        c = self.counters
        if not isinstance(packet, (bytes, bytearray)) or len(packet) < _HEADER.size + _MAC_BYTES:
            c.malformed += 1
            return None
        body, mac = bytes(packet[:-_MAC_BYTES]), bytes(packet[-_MAC_BYTES:])
        magic, version, sender, seq, time_s, period, count = _HEADER.unpack_from(body)
        if magic not in KINDS or version != VERSION or len(body) != _HEADER.size + 4 * count:
            c.malformed += 1
            return None
        if sender >= self.num_nodes or sender == self.node_index:
            c.unknown += 1
            return None
        if not hmac.compare_digest(mac, hmac.new(self._key, body, hashlib.sha256).digest()):
            c.forged += 1
            return None
        values = np.frombuffer(body, dtype=">f4", count=count, offset=_HEADER.size).astype(np.float32)
        if not (np.isfinite(values).all() and np.isfinite(time_s)):
            c.malformed += 1
            return None
        now = self.clock()
        if abs(now - time_s) > self.max_skew_s:
            c.stale += 1
            return None
        if not self._accept_seq(sender, seq):
            c.replayed += 1
            return None
        c.accepted += 1
        return PeerMessage(sender, seq, time_s, period, values, now, KINDS[magic])

    def _accept_seq(self, sender: int, seq: int) -> bool:
        highest = self._highest.get(sender)
        if highest is None:
            self._highest[sender], self._window[sender] = seq, 1
            return True
        if seq > highest:
            shift = seq - highest
            self._window[sender] = ((self._window[sender] << shift) | 1) & ((1 << REPLAY_WINDOW) - 1)
            self._highest[sender] = seq
            return True
        back = highest - seq
        if back >= REPLAY_WINDOW or (self._window[sender] >> back) & 1:
            return False
        self._window[sender] |= 1 << back
        return True


@dataclass
class Neighbor:
    index: int
    address: tuple[str, int]
    last_heard_s: float


@dataclass
class PeerEndpoint:
    """One node's UDP socket for peer messages: send to every peer address, receive and check."""

    codec: PeerCodec
    bind_address: tuple[str, int]
    peer_addresses: Sequence[tuple[str, int]]  # index j: where node j listens (own entry ignored)
    loss_prob: float = 0.0
    seed: int = 0
    neighbors: dict[int, Neighbor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss_prob <= 1.0:
            raise bridge_error("loss_prob", self.loss_prob, "a probability in [0, 1]")
        if len(self.peer_addresses) != self.codec.num_nodes:
            raise bridge_error("peer_addresses", f"{len(self.peer_addresses)} addresses",
                               f"{self.codec.num_nodes}, one per node")
        self._rng = np.random.default_rng(self.seed)
        self._beacon_rng = np.random.default_rng([self.seed, 1])  # beacons never shift the messages' losses
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(self.bind_address)
        self.sock.setblocking(False)

    def send(self, period: int, values: np.ndarray, kind: str = "message", to: Sequence[int] | None = None) -> None:
        """Send to every peer (or only to the indices ``to``); ``kind`` "beacon" for position beacons."""
        packet = self.codec.encode(period, values, kind)
        rng = self._rng if kind == "message" else self._beacon_rng
        for j, address in enumerate(self.peer_addresses):
            if j == self.codec.node_index or (to is not None and j not in to):
                continue
            if self.loss_prob > 0.0 and rng.random() < self.loss_prob:
                self.codec.counters.lost_injected += 1
                continue
            try:
                self.sock.sendto(packet, address)
                self.codec.counters.sent += 1
            except OSError:
                pass  # a peer that is not up yet: the same as a lost packet

    def poll(self, timeout_s: float = 0.0) -> list[PeerMessage]:
        """Every valid message waiting on the socket (never raises on what peers send); waits up to
        ``timeout_s`` for the first one when none is waiting."""
        if timeout_s > 0:
            with contextlib.suppress(OSError, ValueError):
                select.select([self.sock], [], [], timeout_s)
        out = []
        while True:
            try:
                packet, address = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            msg = self.codec.decode(packet)
            if msg is not None:
                self.neighbors[msg.sender] = Neighbor(msg.sender, address, msg.received_s)
                out.append(msg)
        return out

    def alive_neighbors(self, within_s: float) -> tuple[int, ...]:
        now = self.codec.clock()
        return tuple(sorted(j for j, nb in self.neighbors.items() if now - nb.last_heard_s <= within_s))

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
