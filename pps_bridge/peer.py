"""Peer messaging between drones over UDP: the message channel (the paper's ``MSG.lambda`` exchange).

Every packet is authenticated (HMAC-SHA256) with a key of its sender *and* its receiver, and carries
the sender's index, its boot epoch, a sequence number, the sender's clock and the control period it
belongs to::

    magic "SCPM" | version u8 | sender u16 | epoch u64 | seq u64 | time_s f64 | period i32 | count u16
    | count × float32 payload | HMAC-SHA256 (32 bytes) over everything before it

Magic "SCPB" marks a position beacon (payload: position and velocity, world frame, plus the physics
step in lockstep runs; the on-board separation filter's input), sent often but only to the neighbors
near enough to need it; it shares the sender's sequence numbers and every check.

Per-drone keys (`PeerKeys`): node j verifies what i sends it with ``k(i→j) = HMAC(R_j, "from" i)``,
where ``R_j = HMAC(swarm key, "recv" j)`` is j's receive root. A drone is given only its own root and
its n - 1 sending keys (`derive_peer_keys`, a key file per drone), so a holder of drone A's keys
cannot produce a packet that any other drone accepts as B's (that needs ``k(B→C)``). A codec built
from the swarm key itself derives every key: any holder of it can pose as any drone.

Receivers drop, count and never raise on, cheapest check first: malformed packets (size, magic,
version, count; no HMAC computed), unknown senders (not in the swarm, or ourselves), floods (more
than `RATE_LIMIT_HZ` packets a second from one source address, before the HMAC), forged packets
(bad HMAC), non-finite payloads, stale packets (sender clock farther than ``max_skew_s`` from ours),
replays (a sequence number already seen or older than a 64-packet window within the sender's boot
epoch, or an older epoch) and implausible jumps (a sequence number further ahead than the sender
could have sent since its last packet, at `MAX_SEND_HZ`: one such packet no longer locks the sender
out). A newer epoch is a restarted sender: its window starts afresh. `PeerEndpoint.poll` reads at
most `POLL_BUDGET` packets per call, so no flood keeps the node's loop in it. Each authenticated
packet is also a beacon: the sender becomes a discovered neighbor, with its address and the time it
was last heard.

``loss_prob`` drops outgoing copies at random (seeded), for fault tests of the 30 % kind.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import select
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pps_bridge.errors import bridge_error

MAGIC = b"SCPM"
BEACON_MAGIC = b"SCPB"  # the same packet, a position beacon (the on-board separation filter's input)
KINDS = {MAGIC: "message", BEACON_MAGIC: "beacon"}
VERSION = 2  # 2: per-drone keys and the boot epoch
_HEADER = struct.Struct("!4sBHQQdiH")
_MAC_BYTES = 32
REPLAY_WINDOW = 64
MAX_FLOATS = 4096
MAX_PACKET = _HEADER.size + 4 * MAX_FLOATS + _MAC_BYTES
MAX_SEND_HZ = 5000.0  # no sender numbers packets faster than this (a jump beyond it is implausible)
RATE_LIMIT_HZ = 2000.0  # packets a second accepted for checking from one source address (a peer sends < 200)
RATE_BURST = 400.0
RATE_SOURCES = 1024  # source addresses tracked at most (the least recently seen forgotten first)
POLL_BUDGET = 256  # packets read per poll at most (the rest wait for the next cycle)
POLL_BUDGET_S = 0.003  # ... or this many wall seconds


def _root(swarm_key: bytes, index: int) -> bytes:
    return hmac.new(swarm_key, b"scp-recv" + index.to_bytes(2, "big"), hashlib.sha256).digest()


def _pair_key(receive_root: bytes, sender: int) -> bytes:
    return hmac.new(receive_root, b"scp-from" + sender.to_bytes(2, "big"), hashlib.sha256).digest()


@dataclass(frozen=True)
class PeerKeys:
    """One drone's peer keys: its receive root (to check what others send it) and one sending key per
    other drone. Holds nothing that lets it pose as another drone."""

    node_index: int
    num_nodes: int
    receive_root: bytes
    send: dict[int, bytes]

    def to_json(self) -> str:
        return json.dumps({"version": VERSION, "node": self.node_index, "num_nodes": self.num_nodes,
                           "receive": self.receive_root.hex(), "send": {str(j): k.hex() for j, k in self.send.items()}})

    @classmethod
    def from_json(cls, text: str, where: str = "peer keys") -> PeerKeys:
        """Parse a key file's text; a bad one raises `BridgeError` naming ``where``."""
        try:
            d = json.loads(text)
            n, i = int(d["num_nodes"]), int(d["node"])
            keys = cls(i, n, bytes.fromhex(d["receive"]), {int(j): bytes.fromhex(k) for j, k in d["send"].items()})
        except (ValueError, KeyError, TypeError, AttributeError):
            raise bridge_error(where, "<hidden>", "a peer key file (JSON: node, num_nodes, receive, send)") from None
        if not (0 <= i < n and len(keys.receive_root) == 32 and set(keys.send) == set(range(n)) - {i}
                and all(len(k) == 32 for k in keys.send.values())):
            raise bridge_error(where, "<hidden>", "node in [0, n), a 32-byte receive root and one 32-byte key "
                                                   "for each other node")
        return keys


def derive_peer_keys(swarm_key: bytes, node_index: int, num_nodes: int) -> PeerKeys:
    """What drone ``node_index`` is given (by whoever holds the swarm key: the launcher, a ground station)."""
    _check_swarm_key(swarm_key)
    send = {j: _pair_key(_root(bytes(swarm_key), j), node_index) for j in range(num_nodes) if j != node_index}
    return PeerKeys(node_index, num_nodes, _root(bytes(swarm_key), node_index), send)


def _check_swarm_key(key: object) -> None:
    if not isinstance(key, (bytes, bytearray)) or len(key) < 16:
        raise bridge_error("swarm_key", "<hidden>", "bytes, at least 16 of them (32 random bytes recommended)")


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
    epoch: int = 0


@dataclass
class PeerCounters:
    """What the receiver dropped, by reason, and what it accepted and sent."""

    accepted: int = 0
    malformed: int = 0
    unknown: int = 0
    forged: int = 0
    replayed: int = 0
    stale: int = 0
    rate_limited: int = 0
    implausible: int = 0
    restarts: int = 0  # senders seen with a newer boot epoch (accepted: they rejoin)
    sent: int = 0
    lost_injected: int = 0

    @property
    def dropped(self) -> int:
        return (self.malformed + self.unknown + self.forged + self.replayed + self.stale + self.rate_limited
                + self.implausible)


@dataclass
class _SenderWindow:
    epoch: int
    highest: int
    bits: int  # bit b set: highest - b was seen
    time_s: float  # the sender's clock on its highest packet


class _RateLimiter:
    """A token bucket per source address (`RATE_LIMIT_HZ`, burst `RATE_BURST`), `RATE_SOURCES` at most."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._buckets: OrderedDict[object, tuple[float, float]] = OrderedDict()

    def allow(self, source: object) -> bool:
        now = self.clock()
        tokens, then = self._buckets.pop(source, (RATE_BURST, now))
        tokens = min(RATE_BURST, tokens + (now - then) * RATE_LIMIT_HZ)
        ok = tokens >= 1.0
        self._buckets[source] = (tokens - 1.0 if ok else tokens, now)
        if len(self._buckets) > RATE_SOURCES:
            self._buckets.popitem(last=False)
        return ok


class PeerCodec:
    """Encode and authenticate packets for one node; check incoming ones (no sockets here).

    ``keys``: this drone's `PeerKeys`, or the swarm key (every key derived from it)."""

    def __init__(self, keys: bytes | PeerKeys, node_index: int, num_nodes: int, max_skew_s: float = 2.0,
                 clock: Callable[[], float] = time.time, epoch: int | None = None) -> None:
        if not (isinstance(num_nodes, int) and num_nodes >= 1 and 0 <= node_index < num_nodes):
            raise bridge_error("node_index", node_index, f"an integer in [0, {num_nodes - 1}]")
        if isinstance(keys, PeerKeys):
            if (keys.node_index, keys.num_nodes) != (node_index, num_nodes):
                raise bridge_error("peer keys", f"node {keys.node_index} of {keys.num_nodes}",
                                   f"the keys of node {node_index} of {num_nodes}")
            self._swarm_key = None
            self._keys = keys
        else:
            _check_swarm_key(keys)
            self._swarm_key = bytes(keys)
            self._keys = None
        if not max_skew_s > 0:
            raise bridge_error("max_skew_s", max_skew_s, "a number > 0 (seconds)")
        self.node_index = node_index
        self.num_nodes = num_nodes
        self.max_skew_s = float(max_skew_s)
        self.clock = clock
        # the boot epoch: this process's start (µs of wall time), so a restart numbers above it
        self.epoch = int(time.time() * 1e6) if epoch is None else int(epoch)
        self._seq = 0
        self._windows: dict[int, _SenderWindow] = {}
        self._recv_keys: dict[int, bytes] = {}
        self._send_keys: dict[tuple[int, int], bytes] = {}
        self.rate = _RateLimiter()
        self.counters = PeerCounters()

    def _send_key(self, to: int) -> bytes:
        if self._keys is not None:
            key = self._keys.send.get(to)
            if key is None:
                raise bridge_error("peer packet recipient", to, f"another node in [0, {self.num_nodes - 1}]")
            return key
        pair = (self.node_index, to)
        if pair not in self._send_keys:
            self._send_keys[pair] = _pair_key(_root(self._swarm_key, to), self.node_index)
        return self._send_keys[pair]

    def _recv_key(self, sender: int) -> bytes:
        key = self._recv_keys.get(sender)
        if key is None:
            root = self._keys.receive_root if self._keys is not None else _root(self._swarm_key, self.node_index)
            key = self._recv_keys[sender] = _pair_key(root, sender)
        return key

    def body(self, period: int, values: np.ndarray, kind: str = "message") -> bytes:
        """The packet without its MAC (one sequence number, sealed for each recipient by `seal`)."""
        magic = {v: k for k, v in KINDS.items()}.get(kind)
        if magic is None:
            raise bridge_error("peer packet kind", kind, tuple(KINDS.values()))
        payload = np.asarray(values, dtype=">f4").ravel()
        if payload.size > MAX_FLOATS or not np.isfinite(payload).all():
            raise bridge_error("message", f"{payload.size} floats", f"at most {MAX_FLOATS} finite floats")
        self._seq += 1
        return _HEADER.pack(magic, VERSION, self.node_index, self.epoch, self._seq, self.clock(), int(period),
                            payload.size) + payload.tobytes()

    def seal(self, body: bytes, to: int) -> bytes:
        return body + hmac.new(self._send_key(to), body, hashlib.sha256).digest()

    def encode(self, period: int, values: np.ndarray, kind: str = "message", *, to: int) -> bytes:
        """One packet for node ``to``."""
        return self.seal(self.body(period, values, kind), to)

    def decode(self, packet: bytes, source: object = None) -> PeerMessage | None:
        """The message if the packet is well-formed, authentic, fresh and new; else None (counted).
        ``source`` (the sender's address) is rate-limited before any HMAC is computed."""
        c = self.counters
        if not isinstance(packet, (bytes, bytearray)) or not _HEADER.size + _MAC_BYTES <= len(packet) <= MAX_PACKET \
                or bytes(packet[:4]) not in KINDS or packet[4] != VERSION:
            c.malformed += 1
            return None
        body, mac = bytes(packet[:-_MAC_BYTES]), bytes(packet[-_MAC_BYTES:])
        magic, _version, sender, epoch, seq, time_s, period, count = _HEADER.unpack_from(body)
        if len(body) != _HEADER.size + 4 * count:
            c.malformed += 1
            return None
        if sender >= self.num_nodes or sender == self.node_index:
            c.unknown += 1
            return None
        if source is not None and not self.rate.allow(source):
            c.rate_limited += 1
            return None
        if not hmac.compare_digest(mac, hmac.new(self._recv_key(sender), body, hashlib.sha256).digest()):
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
        verdict = self._accept_seq(sender, epoch, seq, time_s)
        if verdict != "ok":
            setattr(c, verdict, getattr(c, verdict) + 1)
            return None
        c.accepted += 1
        return PeerMessage(sender, seq, time_s, period, values, now, KINDS[magic], epoch)

    def _accept_seq(self, sender: int, epoch: int, seq: int, time_s: float) -> str:
        """"ok", "replayed" or "implausible" (the window is changed only for "ok")."""
        w = self._windows.get(sender)
        if w is None or epoch > w.epoch:
            if w is not None:
                self.counters.restarts += 1  # a restarted sender: its window starts afresh
            self._windows[sender] = _SenderWindow(epoch, seq, 1, time_s)
            return "ok"
        if epoch < w.epoch:
            return "replayed"  # from a boot before the sender's current one
        if seq > w.highest:
            jump = seq - w.highest
            if jump > REPLAY_WINDOW and jump > MAX_SEND_HZ * max(time_s - w.time_s, 0.0) + REPLAY_WINDOW:
                return "implausible"  # further ahead than the sender can have counted: not taken
            w.bits = ((w.bits << jump) | 1) & ((1 << REPLAY_WINDOW) - 1)
            w.highest, w.time_s = seq, time_s
            return "ok"
        back = w.highest - seq
        if back >= REPLAY_WINDOW or (w.bits >> back) & 1:
            return "replayed"
        w.bits |= 1 << back
        return "ok"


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
        body = self.codec.body(period, values, kind)
        rng = self._rng if kind == "message" else self._beacon_rng
        for j, address in enumerate(self.peer_addresses):
            if j == self.codec.node_index or (to is not None and j not in to):
                continue
            if self.loss_prob > 0.0 and rng.random() < self.loss_prob:
                self.codec.counters.lost_injected += 1
                continue
            try:
                self.sock.sendto(self.codec.seal(body, j), address)
                self.codec.counters.sent += 1
            except OSError:
                pass  # a peer that is not up yet: the same as a lost packet

    def poll(self, timeout_s: float = 0.0) -> list[PeerMessage]:
        """The valid messages waiting on the socket (never raises on what peers send), at most
        `POLL_BUDGET` packets or `POLL_BUDGET_S` of reading (a flood waits for the next call); waits
        up to ``timeout_s`` for the first one when none is waiting."""
        if timeout_s > 0:
            with contextlib.suppress(OSError, ValueError):
                select.select([self.sock], [], [], timeout_s)
        out = []
        deadline = time.monotonic() + POLL_BUDGET_S
        for k in range(POLL_BUDGET):
            if k and not k % 16 and time.monotonic() > deadline:
                break
            try:
                packet, address = self.sock.recvfrom(MAX_PACKET + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            msg = self.codec.decode(packet, address)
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
