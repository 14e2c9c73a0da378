"""Radio backends behind one protocol: tune, set power, measure.

`RadioBackend`: ``set_center_frequency_hz``, ``set_bandwidth_hz``, ``set_tx_power_dbm`` and
``measure()`` → `RadioMeasurement` (noise, interference, gain/SINR per neighbor slot, neighbor
table, plus — where the backend runs the data plane, as the simulated one does — the transport
counters). Two backends:

* `SimulatedRadio`: a client of the radio-medium emulator (`pps_bridge.medium`): it reports the
  vehicle's position and the node's settings, and receives what `swarm_env`'s radio model and fluid
  data plane say this radio measures at the vehicles' reported positions.
* `SoapySdrRadio` (SoapySDR Python bindings) and `UhdRadio` (UHD Python bindings), for real
  SDRs such as the B205mini: tuning, bandwidth and TX gain through the per-radio calibration
  table; ``measure()`` reports the noise floor from received samples. Per-neighbor RSSI/SINR needs
  a modem (packet detection per neighbor) that this package does not ship, so those fields are
  empty for real radios. Their Python bindings come with the system's SDR drivers (apt/conda, not
  pip); missing bindings raise `SdrUnavailableError` saying what to install.
"""

from __future__ import annotations

import contextlib
import math
import socket
import time
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pps_bridge import wire
from pps_bridge.calibration import B205MINI_2_4GHZ, TxGainCalibration
from pps_bridge.errors import BridgeError, bridge_error


class SdrUnavailableError(BridgeError):
    """The SDR library (SoapySDR or UHD Python bindings) is not installed."""


@dataclass
class RadioMeasurement:
    """One radio measurement: the environment's L1/L3/L4 views (keys as in `swarm_env` spaces)."""

    period: int
    time_s: float
    physical: dict[str, Any]
    network: dict[str, Any] = field(default_factory=dict)
    transport: dict[str, Any] = field(default_factory=dict)
    received_s: float = field(default_factory=time.monotonic)


@runtime_checkable
class RadioBackend(Protocol):
    def set_center_frequency_hz(self, frequency_hz: float) -> None: ...

    def set_bandwidth_hz(self, bandwidth_hz: float) -> None: ...

    def set_tx_power_dbm(self, power_dbm: float) -> None: ...

    def measure(self, timeout_s: float) -> RadioMeasurement | None: ...

    def close(self) -> None: ...


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise bridge_error(name, value, "a finite number > 0")
    return float(value)


class SimulatedRadio:
    """The node's radio in the simulated air (the radio-medium emulator at ``medium_address``).

    Besides the radio protocol, it carries the node's network settings to the medium's data plane
    (``send_settings``) and reports positions (``report_position``).
    """

    def __init__(self, node_index: int, medium_address: tuple[str, int], p_min_dbm: float, p_max_dbm: float,
                 frequency_hz: float = 2.4e9, bandwidth_hz: float = 1e6) -> None:
        self.node_index = node_index
        self.medium_address = medium_address
        self.p_min_dbm, self.p_max_dbm = float(p_min_dbm), float(p_max_dbm)
        self.frequency_hz, self.bandwidth_hz = float(frequency_hz), float(bandwidth_hz)
        self.tx_power_dbm = self.p_max_dbm
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.ended = False
        self.bad_datagrams = 0

    def set_center_frequency_hz(self, frequency_hz: float) -> None:
        self.frequency_hz = _positive("frequency_hz", frequency_hz)

    def set_bandwidth_hz(self, bandwidth_hz: float) -> None:
        self.bandwidth_hz = _positive("bandwidth_hz", bandwidth_hz)

    def set_tx_power_dbm(self, power_dbm: float) -> None:
        if not math.isfinite(power_dbm):
            raise bridge_error("tx_power_dbm", power_dbm, f"a number in [{self.p_min_dbm}, {self.p_max_dbm}] dBm")
        self.tx_power_dbm = float(np.clip(power_dbm, self.p_min_dbm, self.p_max_dbm))

    def _send(self, message: dict[str, Any]) -> None:
        with contextlib.suppress(OSError):  # the medium is not up yet: the same as a packet lost in the air
            self.sock.sendto(wire.encode({"node": self.node_index, **message}), self.medium_address)

    def report_position(self, position_m: np.ndarray, velocity_mps: np.ndarray, period: int | None = None) -> None:
        """The vehicle's position; with ``period``: its position at the end of that control period."""
        msg = {"t": "pos", "p": np.asarray(position_m, float), "v": np.asarray(velocity_mps, float)}
        if period is not None:
            msg["period"] = int(period)
        self._send(msg)

    def send_settings(self, period: int, next_hop: np.ndarray, set_rate: np.ndarray,
                      source_rate_bps: np.ndarray, samples: bool = False) -> None:
        """The node's settings for ``period``; ``samples``: its end-of-period position will follow."""
        self._send({"t": "set", "period": int(period), "tx_power_dbm": [self.tx_power_dbm],
                    "next_hop": np.asarray(next_hop, dtype=int), "set_rate": np.asarray(set_rate, dtype=int),
                    "source_rate_bps": np.asarray(source_rate_bps, dtype=float), "samples": bool(samples)})

    def measure(self, timeout_s: float) -> RadioMeasurement | None:
        """The newest measurement that arrives within ``timeout_s`` (None if none)."""
        newest: RadioMeasurement | None = None
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            try:
                data, _ = self.sock.recvfrom(wire.MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                if newest is not None or time.monotonic() >= deadline:
                    return newest
                time.sleep(0.001)
                continue
            except OSError:
                return newest
            msg = wire.decode(data)
            if msg is None or not isinstance(msg.get("period"), int):
                self.bad_datagrams += 1
                continue
            if msg["t"] == "end":
                self.ended = True
                return newest
            if msg["t"] == "meas":
                try:
                    newest = RadioMeasurement(msg["period"], float(msg["time_s"]), msg["L1_physical"],
                                              msg["L3_network"], msg["L4_transport"])
                except (KeyError, TypeError, ValueError):
                    self.bad_datagrams += 1

    def close(self) -> None:
        self.sock.close()


def _import_soapy():
    try:
        import SoapySDR  # type: ignore[import-not-found]
    except ImportError as err:
        raise SdrUnavailableError(
            "radio backend 'soapy': the SoapySDR Python bindings are not installed; install your system's "
            "SoapySDR with Python support (e.g. apt install python3-soapysdr soapysdr-module-uhd) or use "
            "--radio sim") from err
    return SoapySDR


def _import_uhd():
    try:
        import uhd  # type: ignore[import-not-found]
    except ImportError as err:
        raise SdrUnavailableError(
            "radio backend 'uhd': the UHD Python bindings are not installed; install UHD with Python API "
            "(e.g. apt install python3-uhd, or conda install -c conda-forge uhd) or use --radio sim") from err
    return uhd


def noise_dbm_from_samples(samples: np.ndarray, rx_offset_db: float) -> float:
    """Mean received power of complex baseband samples (full scale = 1), shifted by the receiver's
    calibration offset (dBm at the port for a full-scale tone at the current RX gain)."""
    power = float(np.mean(np.abs(np.asarray(samples)) ** 2))
    return 10.0 * math.log10(max(power, 1e-30)) + rx_offset_db


class SoapySdrRadio:
    """A real SDR through SoapySDR (one TX and one RX channel)."""

    def __init__(self, args: str = "driver=uhd", calibration: TxGainCalibration = B205MINI_2_4GHZ,
                 rx_offset_db: float = -60.0, channel: int = 0) -> None:
        soapy = _import_soapy()
        self._soapy = soapy
        self.dev = soapy.Device(args)
        self.calibration, self.rx_offset_db, self.channel = calibration, rx_offset_db, channel
        self.tx_power_dbm = calibration.power_range_dbm[0]

    def set_center_frequency_hz(self, frequency_hz: float) -> None:
        f = _positive("frequency_hz", frequency_hz)
        for direction in (self._soapy.SOAPY_SDR_TX, self._soapy.SOAPY_SDR_RX):
            self.dev.setFrequency(direction, self.channel, f)

    def set_bandwidth_hz(self, bandwidth_hz: float) -> None:
        b = _positive("bandwidth_hz", bandwidth_hz)
        for direction in (self._soapy.SOAPY_SDR_TX, self._soapy.SOAPY_SDR_RX):
            self.dev.setBandwidth(direction, self.channel, b)
            self.dev.setSampleRate(direction, self.channel, b)

    def set_tx_power_dbm(self, power_dbm: float) -> None:
        gain = self.calibration.gain_for_power_dbm(power_dbm)
        self.dev.setGain(self._soapy.SOAPY_SDR_TX, self.channel, gain)
        self.tx_power_dbm = self.calibration.power_dbm_for_gain(gain)

    def measure(self, timeout_s: float) -> RadioMeasurement | None:
        soapy = self._soapy
        stream = self.dev.setupStream(soapy.SOAPY_SDR_RX, soapy.SOAPY_SDR_CF32, [self.channel])
        buf = np.zeros(4096, dtype=np.complex64)
        try:
            self.dev.activateStream(stream)
            result = self.dev.readStream(stream, [buf], len(buf), timeoutUs=int(timeout_s * 1e6))
        finally:
            self.dev.deactivateStream(stream)
            self.dev.closeStream(stream)
        if result.ret <= 0:
            return None
        noise = noise_dbm_from_samples(buf[: result.ret], self.rx_offset_db)
        return RadioMeasurement(-1, time.monotonic(), {"tx_power_dbm": [self.tx_power_dbm], "noise_dbm": [noise]})

    def close(self) -> None:
        self.dev = None


class UhdRadio:
    """A real USRP through UHD's Python API (``uhd.usrp.MultiUSRP``)."""

    def __init__(self, args: str = "type=b200", calibration: TxGainCalibration = B205MINI_2_4GHZ,
                 rx_offset_db: float = -60.0, channel: int = 0) -> None:
        uhd = _import_uhd()
        self._uhd = uhd
        self.usrp = uhd.usrp.MultiUSRP(args)
        self.calibration, self.rx_offset_db, self.channel = calibration, rx_offset_db, channel
        self.tx_power_dbm = calibration.power_range_dbm[0]
        self.rate_hz = 1e6

    def set_center_frequency_hz(self, frequency_hz: float) -> None:
        request = self._uhd.types.TuneRequest(_positive("frequency_hz", frequency_hz))
        self.usrp.set_tx_freq(request, self.channel)
        self.usrp.set_rx_freq(request, self.channel)

    def set_bandwidth_hz(self, bandwidth_hz: float) -> None:
        b = _positive("bandwidth_hz", bandwidth_hz)
        self.usrp.set_tx_bandwidth(b, self.channel)
        self.usrp.set_rx_bandwidth(b, self.channel)
        self.usrp.set_tx_rate(b, self.channel)
        self.usrp.set_rx_rate(b, self.channel)
        self.rate_hz = b

    def set_tx_power_dbm(self, power_dbm: float) -> None:
        gain = self.calibration.gain_for_power_dbm(power_dbm)
        self.usrp.set_tx_gain(gain, self.channel)
        self.tx_power_dbm = self.calibration.power_dbm_for_gain(gain)

    def measure(self, timeout_s: float) -> RadioMeasurement | None:
        samples = self.usrp.recv_num_samps(4096, self.usrp.get_rx_freq(self.channel), self.rate_hz,
                                           [self.channel], self.usrp.get_rx_gain(self.channel))
        if samples is None or np.size(samples) == 0:
            return None
        noise = noise_dbm_from_samples(samples, self.rx_offset_db)
        return RadioMeasurement(-1, time.monotonic(), {"tx_power_dbm": [self.tx_power_dbm], "noise_dbm": [noise]})

    def close(self) -> None:
        self.usrp = None


RADIO_BACKENDS = ("sim", "soapy", "uhd")


def make_sdr_radio(kind: str, args: str | None = None, calibration: TxGainCalibration = B205MINI_2_4GHZ):
    """A real-SDR backend by name (``soapy`` or ``uhd``); raises `SdrUnavailableError` without bindings."""
    if kind == "soapy":
        return SoapySdrRadio(args or "driver=uhd", calibration)
    if kind == "uhd":
        return UhdRadio(args or "type=b200", calibration)
    raise bridge_error("radio", kind, RADIO_BACKENDS)
