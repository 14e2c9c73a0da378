"""One MAVLink 2 connection over UDP, with its own pymavlink MAVLink object.

pymavlink's ``mavutil.mavlink_connection(dialect=...)`` switches a process-global dialect and picks
MAVLink 1 or 2 from the ``MAVLINK20`` environment variable. A swarm process may hold several
connections, so each `MavlinkUdpLink` builds its own ``pymavlink.dialects.v20.ardupilotmega.MAVLink``
(the ArduPilot dialect includes ``common``): MAVLink 2 framing always, no globals.

Addressing follows pymavlink's ``udpin``/``udpout``: with ``remote`` set, packets go there
(``udpout``); without it the link answers whoever last sent to it (``udpin``).

Pinning (``pin=True``, what a companion uses): answering the last sender lets any datagram on the
port redirect the setpoint stream (1-byte junk at ~180 Hz sent a vehicle to LOITER). A pinned link
talks to one peer only: the configured ``remote``, or else the address of the first HEARTBEAT from
the expected system and component (``expect_system`` / ``expect_component``). Datagrams from any other
address are dropped unparsed (``foreign_datagrams``) and frames from other ids are dropped
(``foreign_frames``). A learnt (not configured) peer silent for ``repin_after_s`` may be replaced by
the next address that sends such a HEARTBEAT (a restarted autopilot on a new port).

Signing (optional): pass a 32-byte ``signing_key``; outgoing packets are signed and, with
``require_signing``, unsigned incoming packets are dropped (the MAVLink 2 signing protocol:
timestamps in 10 µs units since 2015-01-01, one stream per system, component and link id).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.errors import bridge_error

MAVLINK_EPOCH_OFFSET_S = 1_420_070_400  # MAVLink signing timestamps count 10 µs units from 2015-01-01


class MavlinkUdpLink:
    """A UDP MAVLink 2 endpoint: ``send(msg)``, ``recv(timeout_s)`` → decoded messages."""

    def __init__(self, local: tuple[str, int] = ("127.0.0.1", 0), remote: tuple[str, int] | None = None, *,
                 source_system: int = 255, source_component: int = 190, signing_key: bytes | None = None,
                 require_signing: bool = False, link_id: int = 0, pin: bool = False,
                 expect_system: int | None = None, expect_component: int | None = None,
                 repin_after_s: float = 5.0) -> None:
        for name, v in (("source_system", source_system), ("source_component", source_component)):
            if not (isinstance(v, int) and 0 < v < 256):
                raise bridge_error(name, v, "an integer in [1, 255]")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(local)
        self.sock.setblocking(False)
        self.remote = remote
        self._send_lock = threading.Lock()
        self.mav = mavlink2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self.bad_packets = 0
        self.received = 0
        self.pin = bool(pin)
        self.expect_system, self.expect_component = expect_system, expect_component
        self.repin_after_s = float(repin_after_s)
        self.pinned_address: tuple[str, int] | None = remote if pin else None
        self._pin_fixed = pin and remote is not None  # a configured peer is never replaced
        self._last_pinned_s = time.monotonic()
        self.foreign_datagrams = 0  # from an address other than the pinned peer (dropped unparsed)
        self.foreign_frames = 0  # valid frames from an unexpected system or component (dropped)
        self.pins = 0  # times a peer was learnt (1 normally; more after a restarted autopilot)
        if signing_key is not None:
            if not isinstance(signing_key, (bytes, bytearray)) or len(signing_key) != 32:
                raise bridge_error("signing_key", "<hidden>", "exactly 32 bytes")
            sg = self.mav.signing
            sg.secret_key = bytes(signing_key)
            sg.link_id = link_id
            sg.sign_outgoing = True
            sg.timestamp = int((time.time() - MAVLINK_EPOCH_OFFSET_S) * 100_000)
            # required: every unsigned or badly signed frame refused (and counted in reject_count)
            sg.allow_unsigned_callback = lambda _mav, _msgid: not require_signing

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    # the MAVLink object writes through this "file"
    def write(self, buf: bytes) -> None:
        if self.remote is None:
            return
        with contextlib.suppress(OSError):  # nobody listening yet (ICMP unreachable): like a lost packet
            self.sock.sendto(buf, self.remote)

    def send(self, msg: Any) -> None:
        with self._send_lock:
            self.mav.send(msg)

    def recv(self, timeout_s: float = 0.0) -> list[Any]:
        """Every message that arrives within ``timeout_s`` of the first wait (never raises on junk)."""
        out: list[Any] = []
        try:
            ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return out
        if not ready:
            return out
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            candidate = False
            if self.pin:
                if addr != self.pinned_address:
                    if self.pinned_address is not None and (
                            self._pin_fixed or time.monotonic() - self._last_pinned_s < self.repin_after_s):
                        self.foreign_datagrams += 1  # not our autopilot: never parsed, never answered
                        continue
                    candidate = True  # no peer yet (or it went silent): may pin on a valid HEARTBEAT
            elif self.remote is None or self._learns:
                self.remote = addr
            msgs = self._parse(data)
            if self.pin:
                msgs = self._expected(msgs)
                if candidate:
                    if not any(m.get_type() == "HEARTBEAT" for m in msgs):
                        self.foreign_datagrams += 1
                        continue
                    self.pinned_address = self.remote = addr
                    self.pins += 1
                if msgs:
                    self._last_pinned_s = time.monotonic()
            self.received += len(msgs)
            out += msgs
        return out

    def _parse(self, data: bytes) -> list[Any]:
        """The datagram's valid frames (bad ones counted); the parser starts afresh after it."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises MAVError (bad signature, unsigned) and struct errors on junk
            self.bad_packets += 1
            msgs = []
        self._reset_parser()  # a datagram holds whole frames: a partial one must not eat the next datagram
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_packets += 1
            else:
                good.append(m)
        return good

    def _expected(self, msgs: list[Any]) -> list[Any]:
        """Only the frames of the expected system and component (the others counted)."""
        keep = [m for m in msgs if (self.expect_system is None or m.get_srcSystem() == self.expect_system)
                and (self.expect_component is None or m.get_srcComponent() == self.expect_component)]
        self.foreign_frames += len(msgs) - len(keep)
        return keep

    @property
    def signing_rejected(self) -> int:
        """Incoming frames refused by signing: a bad signature, or unsigned where signing is required."""
        return int(self.mav.signing.reject_count)

    _learns = False

    def _reset_parser(self) -> None:
        """Drop whatever the parser kept of an incomplete frame (pymavlink's initial parser state)."""
        mav = self.mav
        if mav.buf_len():
            self.bad_packets += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def close(self) -> None:
        self.sock.close()


def udpin(address: tuple[str, int], **kwargs: Any) -> MavlinkUdpLink:
    """Listen on ``address`` and answer whoever talks to us (like pymavlink's ``udpin:``)."""
    link = MavlinkUdpLink(local=address, remote=None, **kwargs)
    link._learns = True
    return link


def udpout(address: tuple[str, int], **kwargs: Any) -> MavlinkUdpLink:
    """Send to ``address`` from an ephemeral port (like pymavlink's ``udpout:``)."""
    return MavlinkUdpLink(local=("0.0.0.0" if address[0] != "127.0.0.1" else "127.0.0.1", 0), remote=address,
                          **kwargs)


def parse_connection(text: str, autopilot: tuple[str, int] | None = None, **kwargs: Any) -> MavlinkUdpLink:
    """``udpin:HOST:PORT`` or ``udpout:HOST:PORT`` (pymavlink's connection-string forms for UDP);
    ``autopilot``: for ``udpin``, the one address to talk to (a pinned link takes nothing else)."""
    try:
        kind, host, port = text.split(":")
        address = (host, int(port))
    except ValueError:
        raise bridge_error("connection", text, "'udpin:HOST:PORT' or 'udpout:HOST:PORT'") from None
    if kind == "udpin":
        if autopilot is not None:
            return MavlinkUdpLink(local=address, remote=autopilot, **kwargs)
        return udpin(address, **kwargs)
    if kind == "udpout":
        return udpout(address, **kwargs)
    raise bridge_error("connection", text, "'udpin:HOST:PORT' or 'udpout:HOST:PORT'")
