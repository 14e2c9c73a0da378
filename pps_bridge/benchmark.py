"""Benchmark: telemetry-to-setpoint latency and achieved setpoint rate per drone, N drones on this machine.

    python -m pps_bridge.benchmark --drones 8 --seconds 10

N emulated vehicles run as separate processes (PX4 and ArduPilot alternating), each streaming
LOCAL_POSITION_NED at ``--telemetry-hz``. This process holds one MAVLink motion driver per drone (its
own link and thread, as on N companion computers) in reactive mode: every position report is turned
into a position setpoint (through the frame conversion and the geofence/speed guard) and sent at
once, on top of the driver's own ``--stream-hz`` setpoint stream. Per drone it reports

* latency: from the moment the driver has decoded a LOCAL_POSITION_NED to the moment the setpoint
  computed from it is handed to the socket (median, 95th percentile, max);
* setpoint rate: setpoints sent per second, and received per second as the vehicle counts them
  (its ``SIM_SP_COUNT`` parameter, read over MAVLink);
* command round trip: COMMAND_LONG → COMMAND_ACK across the processes (median);
* lockstep (then, ``--lockstep-steps``, all drones at once from their own threads): the round trip of
  a lockstep step (setpoint, step command, telemetry at the new clock; median) and the steps each
  drone flies per wall second — the vehicles run with ``--lockstep --physics-hz 20``, which changes
  nothing until the first step.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from tqdm import tqdm

from pps_bridge.frames import VehicleFrame
from pps_bridge.mavlink_link import udpin
from pps_bridge.motion_driver import MavlinkMotionDriver, VehicleTelemetry
from pps_bridge.safety import SetpointGuard
from pps_bridge.swarm import free_base_port, personality_of
from swarm_env.arguments import integer, number

M = mavlink2


class ReactiveProbe:
    """Turns each telemetry sample into a setpoint and records how long that took."""

    def __init__(self, driver: MavlinkMotionDriver, offset_m: np.ndarray) -> None:
        self.driver, self.offset_m = driver, offset_m
        self.latency_s: list[float] = []
        self.active = False
        self.lock = threading.Lock()

    def __call__(self, tel: VehicleTelemetry) -> None:
        if not self.active:
            return
        self.driver.set_position_target(tel.position_m + self.offset_m)
        with self.lock:
            self.latency_s.append(time.monotonic() - tel.received_s)


def read_param(driver: MavlinkMotionDriver, name: str, timeout_s: float = 2.0) -> float | None:
    got: list[float] = []
    previous = driver.link.mav.callback

    def catch(msg, *args, **kwargs):
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
            got.append(msg.param_value)

    driver.link.mav.set_callback(catch)
    try:
        for _ in range(3):
            driver.link.send(M.MAVLink_param_request_read_message(driver.target_system or 1, 1, name.encode(), -1))
            deadline = time.monotonic() + timeout_s / 3
            while not got and time.monotonic() < deadline:
                time.sleep(0.01)
            if got:
                return float(got[-1])
        return None
    finally:
        driver.link.mav.callback = previous


def lockstep_rates(drivers: list[MavlinkMotionDriver], steps: int) -> list[tuple[float, float]]:
    """(median step round trip in ms, steps per wall second) per drone, all drones stepping at once."""
    out: list[tuple[float, float]] = [(float("nan"), float("nan"))] * len(drivers)

    def fly(k: int, d: MavlinkMotionDriver) -> None:
        d.lockstep_step(0.0)
        times = []
        t0 = time.monotonic()
        for _ in range(steps):
            t = time.monotonic()
            d.lockstep_step(1.0 / LOCKSTEP_HZ)
            times.append(time.monotonic() - t)
        out[k] = (float(np.median(times) * 1e3), steps / (time.monotonic() - t0))
        d.lockstep_release()

    threads = [threading.Thread(target=fly, args=(k, d)) for k, d in enumerate(drivers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


LOCKSTEP_HZ = 20.0


def run(drones: int, seconds: float, telemetry_hz: float, stream_hz: float,
        lockstep_steps: int = 200) -> list[dict[str, float]]:
    base = free_base_port(span=drones + 1)
    procs = []
    drivers: list[MavlinkMotionDriver] = []
    try:
        for i in range(drones):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "pps_bridge", "emulate", "--index", str(i), "--personality",
                 personality_of("mixed", i), "--base-port", str(base), "--speed", "1", "--lockstep",
                 "--physics-hz", str(LOCKSTEP_HZ)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        guard = SetpointGuard(np.array([-50.0, -50.0, 0.0]), np.array([50.0, 50.0, 20.0]), 1.0)
        probes = []
        for i in range(drones):
            link = udpin(("127.0.0.1", base + i), source_system=i + 1, source_component=191)
            d = MavlinkMotionDriver(link, VehicleFrame(), guard, stream_hz=stream_hz, target_system=i + 1)
            probe = ReactiveProbe(d, np.array([0.0, 0.0, 0.0]))
            d.on_telemetry = probe
            drivers.append(d.start())
            probes.append(probe)
        for d in drivers:
            d.connect(60.0)
            d.request_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, telemetry_hz)
        for d in drivers:
            d.takeoff(1.5)
        rtt = [[] for _ in drivers]
        for k, d in enumerate(drivers):
            for _ in range(5):
                t0 = time.monotonic()
                d.command(M.MAV_CMD_REQUEST_MESSAGE, float(M.MAVLINK_MSG_ID_HOME_POSITION))
                rtt[k].append(time.monotonic() - t0)
        counts0 = [read_param(d, "SIM_SP_COUNT") for d in drivers]
        sent0 = [d.setpoints_sent for d in drivers]
        for p in probes:
            p.active = True
        t0 = time.monotonic()
        for _ in tqdm(range(int(seconds * 10)), desc=f"{drones} drones", unit="0.1s", leave=False, disable=None):
            time.sleep(0.1)
        for p in probes:
            p.active = False
        wall = time.monotonic() - t0
        counts1 = [read_param(d, "SIM_SP_COUNT") for d in drivers]
        sent1 = [d.setpoints_sent for d in drivers]
        steps = lockstep_rates(drivers, lockstep_steps) if lockstep_steps > 0 else [(float("nan"),) * 2] * drones
        rows = []
        for k, (d, p) in enumerate(zip(drivers, probes, strict=True)):
            lat = np.array(p.latency_s or [np.nan]) * 1e3  # nan, not a crash, when no telemetry came back
            received = (counts1[k] - counts0[k]) / wall if None not in (counts0[k], counts1[k]) else float("nan")
            rows.append({"drone": k, "personality": d.personality, "latency_p50_ms": float(np.median(lat)),
                         "latency_p95_ms": float(np.percentile(lat, 95)), "latency_max_ms": float(lat.max()),
                         "sent_hz": (sent1[k] - sent0[k]) / wall, "received_hz": received,
                         "ack_rtt_ms": float(np.median(rtt[k]) * 1e3), "lockstep_step_ms": steps[k][0],
                         "lockstep_steps_hz": steps[k][1]})
        return rows
    finally:
        for d in drivers:
            d.close()
        for p in procs:
            p.kill()
        for p in procs:
            p.wait(timeout=5)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pps_bridge.benchmark", description=__doc__.split("\n")[0])
    ap.add_argument("--drones", type=integer(1, 255, note="one MAVLink system id each"), default=8,
                    help="emulated vehicles (default 8)")
    ap.add_argument("--seconds", type=number(minimum=1, unit="s"), default=10.0, help="measured flight time")
    ap.add_argument("--telemetry-hz", type=number(above=0, unit="Hz"), default=50.0,
                    help="LOCAL_POSITION_NED rate asked of each vehicle")
    ap.add_argument("--stream-hz", type=number(above=2, unit="Hz; PX4 leaves offboard below 2 Hz"), default=10.0,
                    help="setpoint stream rate")
    ap.add_argument("--lockstep-steps", type=integer(0, note="0: skip"), default=200,
                    help="lockstep steps per drone (0: skip)")
    args = ap.parse_args(argv)
    rows = run(args.drones, args.seconds, args.telemetry_hz, args.stream_hz, args.lockstep_steps)
    print(f"{args.drones} drones, LOCAL_POSITION_NED at {args.telemetry_hz:g} Hz, stream {args.stream_hz:g} Hz, "
          f"{args.seconds:g} s")
    print("drone  autopilot  latency p50 / p95 / max (ms)   setpoints sent / received (Hz)   ack RTT (ms)"
          "   lockstep step (ms)  steps/s")
    for r in rows:
        print(f"{r['drone']:5d}  {r['personality']:9s}  {r['latency_p50_ms']:6.3f} / {r['latency_p95_ms']:6.3f} / "
              f"{r['latency_max_ms']:7.2f}       {r['sent_hz']:7.1f} / {r['received_hz']:7.1f}"
              f"               {r['ack_rtt_ms']:6.2f}         {r['lockstep_step_ms']:6.2f}        "
              f"{r['lockstep_steps_hz']:6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
