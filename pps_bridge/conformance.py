"""Bridge conformance checks: run any motion driver or radio backend through the bridge's contract
(like PettingZoo's API tests for environments).

    from pps_bridge.conformance import check_motion_driver, check_radio_backend
    report = check_motion_driver(my_driver)       # raises ConformanceError on the first broken rule
    print(report)

A motion driver must: connect and name its autopilot personality; report telemetry (finite world
position and velocity) that keeps arriving; take off to the requested height; follow position and
velocity setpoints; keep setpoints inside its geofence and speed limit; hold (the autopilot's hold
mode) and land. A radio backend must: accept centre frequency, bandwidth and tx power in range and
reject NaN/negative values with a `ValueError` naming the field; return from ``measure`` within the
timeout, with either None or a `RadioMeasurement` whose physical view has finite ``tx_power_dbm``
and ``noise_dbm`` and whose per-neighbor arrays agree in length.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pps_bridge.modes import HOLD_MODE, LAND_MODE, PERSONALITIES
from pps_bridge.radio import RadioMeasurement

NEIGHBOR_FIELDS = {"L1_physical": ("gain_db", "sinr_in_db", "sinr_out_db"),
                   "L3_network": ("neighbor_id", "neighbor_in_range", "neighbor_distance_m")}


class ConformanceError(AssertionError):
    """A driver or backend broke a rule of the bridge's contract (the message names the rule)."""


@dataclass
class ConformanceReport:
    subject: str
    passed: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        return f"{self.subject}: {len(self.passed)} checks passed: " + ", ".join(self.passed)


def _wait(pred: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def _check(report: ConformanceReport, name: str, ok: bool, detail: str = "") -> None:
    if not ok:
        raise ConformanceError(f"{report.subject}: {name} failed{': ' + detail if detail else ''}")
    report.passed.append(name)


def check_motion_driver(driver: Any, *, takeoff_altitude_m: float = 1.5, move_m: float = 1.0,
                        tolerance_m: float = 0.25, timeout_s: float = 30.0) -> ConformanceReport:
    """Fly ``driver``'s vehicle through the contract (it must be on the ground, in a safe place)."""
    r = ConformanceReport(type(driver).__name__)
    for method in ("connect", "takeoff", "set_position_target", "set_velocity_target", "hold", "land",
                   "heartbeat_age_s"):
        _check(r, f"has {method}()", callable(getattr(driver, method, None)))
    personality = driver.connect(timeout_s)
    _check(r, "connect names a personality", personality in PERSONALITIES, repr(personality))

    def tel():
        return getattr(driver, "telemetry", None)

    _check(r, "telemetry arrives", _wait(lambda: tel() is not None, timeout_s))
    first = tel()
    _check(r, "telemetry is finite", np.isfinite(first.position_m).all() and np.isfinite(first.velocity_mps).all())
    _check(r, "telemetry keeps arriving", _wait(lambda: tel().received_s > first.received_s, 2.0))
    _check(r, "heartbeat is fresh", driver.heartbeat_age_s() < 3.0, f"{driver.heartbeat_age_s():.2f} s")
    home = np.array(first.position_m, dtype=float)
    driver.takeoff(takeoff_altitude_m, timeout_s=timeout_s)
    _check(r, "takeoff reaches the height",
           abs(tel().position_m[2] - home[2] - takeoff_altitude_m) < tolerance_m, f"{tel().position_m}")
    target = home + np.array([move_m, 0.0, takeoff_altitude_m])
    driver.set_position_target(target)
    _check(r, "follows a position setpoint",
           _wait(lambda: np.linalg.norm(tel().position_m - target) < tolerance_m, timeout_s), f"{tel().position_m}")
    driver.set_velocity_target([0.0, 0.5, 0.0])
    _check(r, "follows a velocity setpoint", _wait(lambda: tel().velocity_mps[1] > 0.3, timeout_s),
           f"{tel().velocity_mps}")
    guard = getattr(driver, "guard", None)
    if guard is not None:
        outside = guard.fence_max_m + 100.0
        clipped = guard.position(outside)
        _check(r, "geofence clips positions", bool(np.all(clipped <= guard.fence_max_m)))
        fast = guard.velocity([100.0, 0.0, 0.0])
        _check(r, "speed limit caps velocities", float(np.linalg.norm(fast)) <= guard.max_speed_mps + 1e-9)
    driver.hold()
    _check(r, "hold enters the hold mode", _wait(lambda: driver.mode == HOLD_MODE[personality], 5.0), driver.mode)
    here = np.array(tel().position_m)
    time.sleep(0.5)
    _check(r, "hold keeps position", np.linalg.norm(tel().position_m - here) < tolerance_m + 0.3)
    driver.land()
    _check(r, "land lands", _wait(lambda: tel().position_m[2] - home[2] < 0.1 and abs(tel().velocity_mps[2]) < 0.05,
                                  timeout_s), f"{tel().position_m}")
    _check(r, "land mode reported", driver.mode == LAND_MODE[personality] or not getattr(driver, "armed", False))
    return r


def check_radio_backend(radio: Any, *, power_dbm: float = 0.0, measurement_timeout_s: float = 2.0,
                        expect_measurement: bool = True) -> ConformanceReport:
    """Run ``radio`` through the radio contract (tuning, power, measurement)."""
    r = ConformanceReport(type(radio).__name__)
    for method in ("set_center_frequency_hz", "set_bandwidth_hz", "set_tx_power_dbm", "measure", "close"):
        _check(r, f"has {method}()", callable(getattr(radio, method, None)))
    radio.set_center_frequency_hz(2.4e9)
    radio.set_bandwidth_hz(1e6)
    radio.set_tx_power_dbm(power_dbm)
    r.passed.append("accepts valid settings")
    for setter, bad in (("set_center_frequency_hz", -1.0), ("set_bandwidth_hz", math.nan),
                        ("set_tx_power_dbm", math.nan)):
        try:
            getattr(radio, setter)(bad)
        except ValueError as err:
            _check(r, f"{setter} rejects {bad}", bool(str(err)))
        else:
            _check(r, f"{setter} rejects {bad}", False, "no error raised")
    start = time.monotonic()
    meas = radio.measure(measurement_timeout_s)
    took = time.monotonic() - start
    _check(r, "measure returns within its timeout", took <= measurement_timeout_s + 0.5, f"{took:.2f} s")
    if expect_measurement:
        _check(r, "measure returns a measurement", isinstance(meas, RadioMeasurement), repr(meas))
    if isinstance(meas, RadioMeasurement):
        phys = meas.physical
        for key in ("tx_power_dbm", "noise_dbm"):
            value = np.asarray(phys.get(key, [math.nan]), dtype=float)
            _check(r, f"measurement has finite {key}", value.size >= 1 and bool(np.isfinite(value).all()))
        lengths = {}
        views = {"L1_physical": meas.physical, "L3_network": meas.network}
        for view, keys in NEIGHBOR_FIELDS.items():
            for key in keys:
                if key in views[view]:
                    lengths[key] = len(np.asarray(views[view][key]))
        _check(r, "per-neighbor fields agree in length", len(set(lengths.values())) <= 1, str(lengths))
    return r
