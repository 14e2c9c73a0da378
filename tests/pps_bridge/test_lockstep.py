"""Lockstep: the companion's step commands drive an emulated vehicle's clock (emulator ``lockstep``).

Checked against closed forms of the point-mass model (from rest, a velocity command under the
2 m/s² acceleration limit: x = a t² / 2, then cruise), not against the emulator's own output.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from pps_bridge.emulator import LOCKSTEP_COMMAND, EmulatorConfig
from pps_bridge.errors import BridgeError
from pps_bridge.motion_driver import CommandRejectedError

M = mavlink2
HZ = 20.0
DT = 1.0 / HZ


def _airborne(pair_factory, personality="px4", **config):
    config.setdefault("physics_hz", HZ)
    emu, driver = pair_factory(personality, speed=4.0, **config)
    driver.connect(5.0)
    driver.takeoff(1.5)
    if personality == "px4":
        deadline = time.monotonic() + 5.0
        while driver.mode != "OFFBOARD" and time.monotonic() < deadline:
            time.sleep(0.02)
        assert driver.mode == "OFFBOARD"
    # at rest (the closed forms start from rest): still for half a second
    driver.set_position_target(driver.telemetry.position_m)
    deadline, still_since = time.monotonic() + 15.0, None
    while time.monotonic() < deadline:
        now = time.monotonic()
        if np.linalg.norm(driver.telemetry.velocity_mps) > 1e-6:
            still_since = None
        elif still_since is None:
            still_since = now
        elif now - still_since > 0.5:
            return emu.emulator, driver
        time.sleep(0.02)
    raise AssertionError(f"the vehicle did not come to rest: {driver.telemetry}")


def test_a_vehicle_without_lockstep_refuses_the_step_command(pair_factory):
    _emu, driver = pair_factory("px4")
    driver.connect(5.0)
    with pytest.raises(BridgeError, match="--lockstep"):
        driver.lockstep_step(DT)


def test_emulator_config_names_bad_lockstep_fields():
    with pytest.raises(BridgeError, match="physics_hz"):
        EmulatorConfig(physics_hz=0.0)
    with pytest.raises(BridgeError, match="lockstep"):
        EmulatorConfig(lockstep="yes")


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_each_step_flies_exactly_its_physics_steps_and_nothing_moves_between(pair_factory, personality):
    emu, driver = _airborne(pair_factory, personality, lockstep=True)
    # the clock first, then the command: a setpoint sent while the vehicle still runs on wall time is
    # flown on wall time (on a loaded machine a physics step of it could fly before the clock was taken)
    start = driver.lockstep_step(0.0)  # takes the clock, flies nothing
    assert emu.lockstep_engaged and emu.lockstep_steps == 0
    driver.set_velocity_target([1.0, 0.0, 0.0])  # east, 1 m/s: the speed limit; accel limit 2 m/s²
    x0, t0 = start.position_m.copy(), start.time_boot_ms
    time.sleep(0.3)  # wall time passes, vehicle time does not
    assert driver.telemetry.time_boot_ms == t0
    np.testing.assert_allclose(driver.telemetry.position_m, x0, atol=1e-6)
    for k in range(1, 21):
        tel = driver.lockstep_step(DT)
        assert tel.time_boot_ms - t0 == pytest.approx(1000 * k * DT, abs=1)
        t = k * DT
        # from rest: constant acceleration to 1 m/s (0.5 s), then cruise
        want = 0.5 * 2.0 * t**2 if t <= 0.5 else 0.25 + (t - 0.5)
        assert tel.position_m[0] - x0[0] == pytest.approx(want, abs=2e-5), k
        assert tel.velocity_mps[0] == pytest.approx(min(2.0 * t, 1.0), abs=1e-5)
        np.testing.assert_allclose(tel.position_m[1:], x0[1:], atol=1e-5)
    assert emu.lockstep_steps == 20
    # 2 s of vehicle time passed in lockstep; ArduPilot's 3 s guided velocity timeout has not fired
    assert driver.telemetry.velocity_mps[0] == pytest.approx(1.0, abs=1e-5)


def test_a_retried_step_is_answered_but_not_flown_twice(pair_factory):
    emu, driver = _airborne(pair_factory, lockstep=True)
    driver.set_velocity_target([1.0, 0.0, 0.0])
    driver.lockstep_step(0.0)
    seq = 1000
    _, first = driver.command_reply(LOCKSTEP_COMMAND, DT * 1e6, seq)
    _, again = driver.command_reply(LOCKSTEP_COMMAND, DT * 1e6, seq)  # the same sequence: a retry
    assert again == first and emu.lockstep_steps == 1
    _, later = driver.command_reply(LOCKSTEP_COMMAND, DT * 1e6, seq + 1)
    assert later - first == pytest.approx(1000 * DT, abs=1) and emu.lockstep_steps == 2
    with pytest.raises(CommandRejectedError) as err:  # 30 ms is not a whole number of 50 ms steps
        driver.command_reply(LOCKSTEP_COMMAND, 30_000.0, seq + 2)
    assert err.value.result == M.MAV_RESULT_DENIED
    with pytest.raises(BridgeError, match="physics steps"):
        driver.lockstep_step(0.03)


def test_px4_offboard_loss_counts_vehicle_time_in_lockstep(pair_factory):
    emu, driver = _airborne(pair_factory, lockstep=True)
    driver.set_position_target(driver.telemetry.position_m)
    driver.lockstep_step(0.0)
    driver.stop_streaming()
    time.sleep(1.5)  # > COM_OF_LOSS_T of wall time without setpoints, but the vehicle clock stood still
    assert emu.mode == "OFFBOARD"
    seq = 5000
    for k in range(math.ceil(1.0 / DT) + 2):  # steps without setpoints: > 1 s of vehicle time
        driver.command_reply(LOCKSTEP_COMMAND, DT * 1e6, seq + k)
    assert emu.mode == "LOITER"


def test_the_clock_goes_back_to_wall_time_on_release_or_when_the_companion_goes_silent(pair_factory):
    emu, driver = _airborne(pair_factory, lockstep=True, lockstep_release_s=1.5)
    driver.set_velocity_target([0.5, 0.0, 0.0])
    x0 = driver.lockstep_step(0.0).position_m[0]
    driver.lockstep_release()
    assert not emu.lockstep_engaged
    deadline = time.monotonic() + 5.0  # flying on wall time (however slowly a loaded machine serves it)
    while driver.telemetry.position_m[0] <= x0 + 0.1 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert driver.telemetry.position_m[0] > x0 + 0.1
    driver.set_velocity_target([0.0, 0.0, 0.0])
    driver.lockstep_step(0.0)
    time.sleep(2.5)  # longer than the release time without a step: the companion's heartbeat keeps it
    assert emu.lockstep_engaged and emu.lockstep_releases == 1
    driver.close()  # the companion goes silent
    deadline = time.monotonic() + 4.0
    while emu.lockstep_engaged and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not emu.lockstep_engaged and emu.lockstep_releases == 2  # a lost companion never freezes it


def test_a_stalled_step_retried_by_the_driver_is_flown_once_and_its_late_ack_skipped(pair_factory):
    """The vehicle answers one step after the driver's ack timeout: the driver retries, the vehicle
    acks both tries; the second ack must not be taken for the next step's."""
    emu, driver = _airborne(pair_factory, lockstep=True)
    stall = {"seq": driver._lockstep_seq + 5}
    original = emu.lockstep_step

    def stalled(step_us, seq):
        if int(seq) == stall.get("seq"):
            if not stall.get("stalled"):
                stall["stalled"] = True
                time.sleep(driver.ack_timeout_s + 0.05)
            else:  # the retry, answered once the driver has sent the next step
                time.sleep(0.02)
        elif int(seq) == stall.get("seq", -9) + 1:  # the host busy again before it reads the next step,
            time.sleep(0.05)  # so the retry's ack arrives alone while the driver waits for this one's
        return original(step_us, seq)

    emu.lockstep_step = stalled
    driver.lockstep_step(0.0)
    clocks = [driver.lockstep_step(DT).time_boot_ms for _ in range(12)]
    assert stall.get("stalled")  # the stall happened
    assert np.diff(clocks).tolist() == [round(1000 * DT)] * 11
    assert emu.lockstep_steps == 12 and driver.lockstep_clock_jumps == 0


def test_a_restarted_companion_is_flown_and_odd_rates_step(pair_factory):
    emu, driver = _airborne(pair_factory, lockstep=True, physics_hz=30.0)
    driver.lockstep_step(0.0)
    _, first = driver.command_reply(LOCKSTEP_COMMAND, 1e6 / 30.0, 900)
    _, restarted = driver.command_reply(LOCKSTEP_COMMAND, round(1e6 / 30.0), 1)  # a new count: flown
    assert emu.lockstep_steps == 2 and restarted - first == pytest.approx(1000 / 30.0, abs=1)
