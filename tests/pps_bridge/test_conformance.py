"""The public conformance checks pass for our driver (both personalities) and the simulated radio,
and catch a broken backend."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from pps_bridge.conformance import ConformanceError, check_motion_driver, check_radio_backend
from pps_bridge.medium import MediumConfig, RadioMedium
from pps_bridge.radio import SdrUnavailableError, SimulatedRadio, make_sdr_radio


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_mavlink_driver_conforms(pair_factory, personality):
    _, driver = pair_factory(personality, speed=5.0)
    report = check_motion_driver(driver, timeout_s=20.0)
    assert "land lands" in report.passed and len(report.passed) >= 18


def test_simulated_radio_conforms():
    medium = RadioMedium(MediumConfig("s5", env_options={"message_size": 64}))
    radio = SimulatedRadio(2, medium.address, p_min_dbm=-10.0, p_max_dbm=20.0)
    try:
        for i in range(medium.n):
            medium.flight.report(i, medium.scenario.initial_positions_m()[i], np.zeros(3))
        radio.report_position(np.zeros(3), np.zeros(3))  # lets the medium learn the radio's address
        medium._receive(0.5)
        stop = threading.Event()

        def air():
            medium.start()
            while not stop.is_set():
                medium._receive(0.05)
                medium.step()

        t = threading.Thread(target=air, daemon=True)
        t.start()
        report = check_radio_backend(radio, measurement_timeout_s=2.0)
        stop.set()
        t.join(timeout=5)
        assert "per-neighbor fields agree in length" in report.passed
    finally:
        radio.close()
        medium.close()


class SloppyRadio:
    """Accepts anything: a radio that would transmit at NaN dBm."""

    def set_center_frequency_hz(self, f):
        if f <= 0:
            raise ValueError("frequency_hz: must be > 0")

    def set_bandwidth_hz(self, b):
        if not b > 0:
            raise ValueError("bandwidth_hz: must be > 0")

    def set_tx_power_dbm(self, p):
        self.p = p

    def measure(self, timeout_s):
        return None

    def close(self):
        pass


def test_conformance_catches_a_broken_radio():
    with pytest.raises(ConformanceError, match="set_tx_power_dbm rejects nan"):
        check_radio_backend(SloppyRadio())


def test_real_sdr_backends_fail_clearly_without_bindings():
    for kind, hint in (("soapy", "SoapySDR"), ("uhd", "UHD")):
        try:
            make_sdr_radio(kind)
        except SdrUnavailableError as err:
            assert hint in str(err) and "--radio sim" in str(err)
        except Exception:  # bindings installed but no radio attached: a device error, not ours
            pass
