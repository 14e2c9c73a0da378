"""Command lines: ``swarmcontrol-node``, ``swarmcontrol-emulate``, ``swarmcontrol-demo`` (and the
radio medium, ``python -m pps_bridge medium``). Each ``*_main(argv)`` returns an exit code."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any

from pps_bridge.emulator import DEFAULT_BASE_PORT, EmulatorConfig, VehicleEmulator
from pps_bridge.errors import BridgeError, bridge_error
from pps_bridge.mavlink_link import MavlinkUdpLink
from pps_bridge.modes import PERSONALITIES
from pps_bridge.oplog import LOG_LEVELS, configure_logging, log_event
from pps_bridge.swarm import (
    KEY_ENV,
    PEER_KEYS_ENV,
    PERSONALITY_MIXES,
    SIGNING_KEY_ENV,
    SwarmLaunch,
    SwarmStopped,
    personality_of,
    run_swarm,
)

STATUS_EVERY_S = 1.0  # a running node rewrites its status file this often (atomically)
log = logging.getLogger("pps_bridge.cli")


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"address: got {text!r}; allowed: HOST:PORT") from None


def _peer_list(text: str) -> list[tuple[str, int]]:
    try:
        return [_host_port(a) for a in text.split(",")]
    except argparse.ArgumentTypeError:
        raise BridgeError(f"peers: got {text!r}; allowed: HOST:PORT,HOST:PORT,... one per node") from None


def _swarm_key(path: str | None) -> bytes:
    if path:
        try:
            with open(path, "rb") as f:
                key = f.read().strip()
        except OSError as err:
            why = err.strerror or type(err).__name__
            raise bridge_error("--swarm-key-file", path, f"a readable file with the swarm key ({why})") from None
        try:
            return bytes.fromhex(key.decode())
        except ValueError:
            return key
    text = os.environ.get(KEY_ENV)
    if not text:
        raise BridgeError(f"swarm key: none given; allowed: --swarm-key-file PATH or the {KEY_ENV} variable (hex)")
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise BridgeError(f"{KEY_ENV}: not hex; allowed: 64 hex digits (32 bytes)") from None


def _peer_keys(path: str | None) -> Any:
    """This drone's own peer keys: ``--peer-key-file`` (JSON, `pps_bridge.peer.PeerKeys`), else the
    JSON in the environment variable, else None (the swarm key is used)."""
    from pps_bridge.peer import PeerKeys

    if path:
        try:
            with open(path) as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as err:
            why = getattr(err, "strerror", None) or type(err).__name__
            raise bridge_error("--peer-key-file", path, f"a readable peer key file ({why})") from None
        return PeerKeys.from_json(text, "--peer-key-file")
    text = os.environ.get(PEER_KEYS_ENV)
    return PeerKeys.from_json(text, PEER_KEYS_ENV) if text else None


def _signing_key(path: str | None) -> bytes | None:
    """The MAVLink 2 signing key: ``--signing-key FILE`` (64 hex digits or 32 raw bytes), else hex in
    the environment variable, else None (no signing). Never on the command line itself."""
    flag = "--signing-key"
    if path:
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as err:
            why = err.strerror or type(err).__name__
            raise bridge_error(flag, path, f"a readable file with the signing key ({why})") from None
        try:
            key = bytes.fromhex(raw.decode().strip())
        except (UnicodeDecodeError, ValueError):
            key = raw
    else:
        text = os.environ.get(SIGNING_KEY_ENV)
        if not text:
            return None
        flag = SIGNING_KEY_ENV
        try:
            key = bytes.fromhex(text)
        except ValueError:
            raise BridgeError(f"{SIGNING_KEY_ENV}: not hex; allowed: 64 hex digits (32 bytes)") from None
    if len(key) != 32:
        raise BridgeError(f"{flag}: a {len(key)}-byte key; allowed: 32 bytes (64 hex digits or 32 raw bytes)")
    return key


def _signing_flag(p: argparse.ArgumentParser, who: str) -> None:
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help=f"MAVLink 2 signing key file (64 hex digits or 32 bytes; else hex in ${SIGNING_KEY_ENV}): "
                        f"{who} signs every frame and drops unsigned or badly signed ones")


class _StopEvent(threading.Event):
    """Set by SIGTERM or SIGINT; ``signal_name`` says which."""

    signal_name = ""


def _stop_on_signals() -> _StopEvent:
    stop = _StopEvent()

    def handler(signum: int, _frame: Any) -> None:
        stop.signal_name = signal.Signals(signum).name
        stop.set()

    if threading.current_thread() is threading.main_thread():  # signals can only be caught there
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, handler)
    return stop


def _add_log_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-level", default="info", choices=LOG_LEVELS, help="operator log level (key=value lines)")
    p.add_argument("--log-file", default=None, help="append the log lines here (default: stderr)")


def _port_error(prog: str, flag: str, value: int, span: int = 1) -> str | None:
    """One line naming ``flag`` when ports ``value .. value + span - 1`` are not all valid UDP ports."""
    if isinstance(value, int) and value >= 1 and value + span - 1 <= 65535:
        return None
    top = 65535 - span + 1
    return f"{prog}: {flag}: got {value!r}; allowed: an integer in [1, {top}]" + (
        f" (it and the next {span - 1} ports are used)" if span > 1 else "")


def _fail(line: str) -> int:
    print(line, file=sys.stderr)
    return 2


# --- swarmcontrol-node ----------------------------------------------------------------------------
def node_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmcontrol-node", description="One drone's Programmable Protocol Stack.")
    p.add_argument("--scenario", default="s5", help="mission scenario (registered name)")
    p.add_argument("--agent", required=True, help="this node: its id (e.g. R1) or index")
    p.add_argument("--controller", default="swarmcontrol", help="policy scheme (controllers registry)")
    p.add_argument("--policy-options", default="{}", help="JSON options for the policy factory")
    p.add_argument("--connection", default="udpin:127.0.0.1:14540",
                   help="MAVLink connection: udpin:HOST:PORT / udpout:HOST:PORT, or 'none' for a ground node")
    p.add_argument("--swarm-key-file", help=f"file with the swarm key (else hex in ${KEY_ENV}); with it this "
                                            "drone could pose as any other: give it --peer-key-file instead")
    p.add_argument("--peer-key-file", default=None, metavar="FILE",
                   help=f"this drone's own peer keys (`python -m pps_bridge keys`; else JSON in ${PEER_KEYS_ENV}); "
                        "then no swarm key is needed")
    p.add_argument("--autopilot", type=_host_port, default=None, metavar="HOST:PORT",
                   help="udpin: the autopilot's address, the only one answered (default: the first HEARTBEAT "
                        "of system index + 1, component 1 pins it)")
    _signing_flag(p, "the node")
    p.add_argument("--peer-base-port", type=int, default=14640, help="node j listens for peers at this + j")
    p.add_argument("--peer-host", default="127.0.0.1")
    p.add_argument("--peers", default=None,
                   help="HOST:PORT,HOST:PORT,... where each node (in index order) listens for peer messages; "
                        "default: --peer-host with --peer-base-port + index")
    p.add_argument("--num-peers", type=int, default=None, help="swarm size (default: the scenario's)")
    p.add_argument("--peer-loss", type=float, default=0.0, help="drop this fraction of outgoing peer packets")
    p.add_argument("--peer-deadline", type=float, default=0.25,
                   help="fraction of the control period the decision waits, after the radio's measurement, for "
                        "the last round's messages of the neighbors heard then (0: no wait; late ones count "
                        "in the next round)")
    p.add_argument("--medium", type=_host_port, default=("127.0.0.1", 14740), help="radio medium HOST:PORT")
    p.add_argument("--radio", default="sim", choices=("sim", "soapy", "uhd"))
    p.add_argument("--message-size", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stream-hz", type=float, default=10.0, help="setpoint stream rate (> 2 Hz)")
    p.add_argument("--on-exit", default="land", choices=("land", "hold"))
    p.add_argument("--heartbeat-timeout", type=float, default=3.0,
                   help="seconds without the autopilot's HEARTBEAT before the failsafe hold")
    p.add_argument("--telemetry-timeout", type=float, default=1.0,
                   help="seconds without LOCAL_POSITION_NED (heartbeats arriving) before the failsafe hold")
    p.add_argument("--peer-timeout", type=float, default=5.0)
    p.add_argument("--solution-timeout", type=float, default=5.0)
    p.add_argument("--land-after", type=float, default=10.0, help="seconds of failsafe hold before landing")
    p.add_argument("--fence-margin", type=float, default=0.5, help="geofence = scenario room shrunk by this (m)")
    p.add_argument("--separation-filter", action=argparse.BooleanOptionalAction, default=True,
                   help="on-board separation filter: the simulation's separation barrier on the commanded motion, "
                        "with the neighbors' position beacons (on by default where the scenario has a min "
                        "separation; off: position targets are only moved out of the neighbors' balls)")
    p.add_argument("--latency-compensation", action=argparse.BooleanOptionalAction, default=True,
                   help="move each position target to make up for the decision's latency, so that the period's "
                        "flight ends where the simulation's would (the simulation's flight model, one vehicle)")
    p.add_argument("--origin", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                   help="the swarm's origin in the scenario frame (m)")
    p.add_argument("--home-offset", type=float, nargs=3, default=None, metavar=("DX", "DY", "DZ"),
                   help="this vehicle's home (EKF origin) minus the swarm origin, scenario frame (m); "
                        "default: below its start position, (x, y, 0) - origin")
    p.add_argument("--time-scale", type=float, default=1.0,
                   help="vehicle seconds per wall second: the emulators' --speed (1 on real drones)")
    p.add_argument("--lockstep", action="store_true",
                   help="fly each period step by step against a lockstep emulator (swarmcontrol-emulate --lockstep)")
    p.add_argument("--max-wall-s", type=float, default=3600.0)
    p.add_argument("--status-file", help="the node's state and counters (JSON), rewritten atomically every second "
                                          "while it runs and at exit")
    _add_log_flags(p)
    return p


def node_main(argv: list[str] | None = None) -> int:
    args = node_parser().parse_args(argv)
    bad = _port_error("swarmcontrol-node", "--peer-base-port", args.peer_base_port, args.num_peers or 1) or \
        _port_error("swarmcontrol-node", "--medium", args.medium[1])
    if bad:
        return _fail(bad)
    try:
        configure_logging(f"node{args.agent}", args.log_level, args.log_file)
        return _run_node(args)
    except (ValueError, OSError) as err:  # BridgeError, swarm_env's errors, bad --policy-options JSON, log file
        if args.log_file:  # (on stderr the line below says it)
            log_event(log, logging.ERROR, "node_failed", error=str(err))
        print(f"swarmcontrol-node: {err}", file=sys.stderr)
        return 2


def _run_node(args: argparse.Namespace) -> int:
    from pps_bridge.launch import NodeOptions, build_node, fly_to_start
    from pps_bridge.medium import write_json_atomic
    from pps_bridge.radio import make_sdr_radio

    peer_keys = None if args.swarm_key_file else _peer_keys(args.peer_key_file)
    if args.radio != "sim":
        make_sdr_radio(args.radio)  # raises a clear error without the bindings
        raise BridgeError("radio: real SDRs measure no per-neighbor SINR here; the node needs --radio sim")
    options = NodeOptions(
        scenario=args.scenario, agent=args.agent, controller=args.controller,
        policy_options=json.loads(args.policy_options), connection=args.connection,
        swarm_key=b"" if peer_keys is not None else _swarm_key(args.swarm_key_file), peer_keys=peer_keys,
        peer_base_port=args.peer_base_port, peer_host=args.peer_host,
        autopilot_address=args.autopilot, signing_key=_signing_key(args.signing_key),
        num_peers=len(args.peers.split(",")) if args.peers else args.num_peers, peer_loss=args.peer_loss,
        peer_deadline=args.peer_deadline,
        peer_addresses=_peer_list(args.peers) if args.peers else None,
        medium=args.medium, message_size=args.message_size,
        seed=args.seed, stream_hz=args.stream_hz, on_exit=args.on_exit, heartbeat_timeout_s=args.heartbeat_timeout,
        peer_timeout_s=args.peer_timeout, solution_timeout_s=args.solution_timeout, land_after_s=args.land_after,
        fence_margin_m=args.fence_margin, separation_filter=args.separation_filter,
        latency_compensation=args.latency_compensation,
        origin_m=tuple(args.origin), time_scale=args.time_scale, lockstep=args.lockstep,
        home_offset_m=None if args.home_offset is None else tuple(args.home_offset),
        telemetry_timeout_s=args.telemetry_timeout)
    node, start_m = build_node(options)
    stop = _stop_on_signals()
    t0 = time.monotonic()
    ready_s = None
    last_status = -math.inf

    def write_status(running: bool) -> None:
        if args.status_file:
            node.act_times()
            write_json_atomic(args.status_file, {**node.status(ready_s), "running": running,
                                                 "signal": stop.signal_name or None})

    try:
        try:
            ready_s = fly_to_start(node, start_m, stop)
        except BridgeError as err:  # e.g. --lockstep against an autopilot without it: land, then say why
            node.exit_reason = f"signal {stop.signal_name}" if stop.is_set() else f"setup failed: {err}"
            node.shutdown()
            if stop.is_set():
                return 0
            raise
        log_event(log, logging.INFO, "node_ready", agent=args.agent, ready_s=round(ready_s, 2),
                  takeover=node.takeover or None)
        while not stop.is_set() and not node.finished and time.monotonic() - t0 < args.max_wall_s:
            node.poll_once()
            if time.monotonic() - last_status >= STATUS_EVERY_S:
                write_status(True)
                last_status = time.monotonic()
        if stop.is_set():
            node.exit_reason = f"signal {stop.signal_name}"
        node.exit_reason = node.exit_reason or "--max-wall-s"
        log_event(log, logging.INFO, "node_stopping", reason=node.exit_reason, state=node.safety_state)
        node.shutdown()
    finally:
        write_status(False)
        node.close()
    log_event(log, logging.INFO, "node_exit", reason=node.exit_reason, periods=node.stats.periods)
    return 1 if node.supervisor.finished() else 0


# --- swarmcontrol-emulate -------------------------------------------------------------------------
def emulate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmcontrol-emulate",
                                description="Emulated MAVLink 2 vehicles (PX4 SITL port convention).")
    p.add_argument("--count", type=int, default=1, help="number of vehicles (one process each)")
    p.add_argument("--index", type=int, default=0, help="index of the first vehicle (system id = index + 1)")
    p.add_argument("--personality", default="px4", choices=PERSONALITY_MIXES,
                   help="px4, ardupilot, or mixed (even indices PX4, odd ArduPilot)")
    p.add_argument("--base-port", type=int, default=DEFAULT_BASE_PORT, help="vehicle i sends to base + i")
    p.add_argument("--host", default="127.0.0.1", help="where the vehicle sends its stream")
    p.add_argument("--local-port", type=int, default=0,
                   help="the UDP port vehicle --index binds (PX4 SITL: 14580 + index; 0: any free port)")
    p.add_argument("--speed", type=float, default=1.0, help="flight time runs this many times faster than wall time")
    p.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    p.add_argument("--physics-hz", type=float, default=50.0,
                   help="flight model step rate (the kinematic simulation's: 20)")
    p.add_argument("--lockstep", action="store_true",
                   help="the companion's step commands drive the vehicle clock (PX4 SITL lockstep, companion as clock)")
    p.add_argument("--datalink-loss", default="off", choices=("off", "hold", "rtl", "land"),
                   help="action when no GCS/companion HEARTBEAT came for --datalink-loss-timeout while flying "
                        "(PX4 NAV_DLL_ACT, ArduCopter FS_GCS_ENABLE; hold: PX4 only; off by default, as on both)")
    p.add_argument("--datalink-loss-timeout", type=float, default=None,
                   help="seconds (PX4 COM_DL_LOSS_T: whole, 5-300, default 10; ArduCopter FS_GCS_TIMEOUT: 2-120, "
                        "default 5)")
    _signing_flag(p, "the vehicle (signing required, as on an autopilot with signing on)")
    p.add_argument("--mute-heartbeat-after", type=float, default=None,
                   help="fault injection: stop sending HEARTBEAT after this many seconds airborne")
    _add_log_flags(p)
    return p


def _emulate_args_error(args: argparse.Namespace) -> str | None:
    """The first bad flag, as one line naming it and what it may be (None: all good)."""
    if args.count < 1:
        return f"--count: got {args.count}; allowed: an integer >= 1"
    last = args.index + args.count - 1
    if not 0 <= args.index <= 254 or last > 254:
        return f"--index: got {args.index}; allowed: an integer in [0, {255 - args.count}] (system id = index + 1)"
    if not 1 <= args.base_port <= 65535 - last:
        return f"--base-port: got {args.base_port}; allowed: an integer in [1, {65535 - last}] (vehicle i sends to " \
               f"base + i)"
    if not (math.isfinite(args.speed) and args.speed > 0):
        return f"--speed: got {args.speed}; allowed: a finite number > 0 (flight seconds per wall second)"
    if not (math.isfinite(args.physics_hz) and args.physics_hz > 0):
        return f"--physics-hz: got {args.physics_hz}; allowed: a finite number > 0 (Hz)"
    if args.duration is not None and not args.duration >= 0:
        return f"--duration: got {args.duration}; allowed: a number of seconds >= 0"
    if not 0 <= args.local_port <= 65535 or (args.local_port and args.count > 1):
        return f"--local-port: got {args.local_port}; allowed: 0 (any free port) or a port in [1, 65535], one vehicle"
    try:
        socket.getaddrinfo(args.host, None, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError):
        return f"--host: got {args.host!r}; allowed: an IPv4 address or a resolvable host name"
    try:
        _signing_key(args.signing_key)
    except BridgeError as err:
        return str(err)
    for personality in {personality_of(args.personality, i) for i in range(args.index, last + 1)}:
        try:
            EmulatorConfig(personality=personality, datalink_loss_action=args.datalink_loss,
                           datalink_loss_timeout_s=args.datalink_loss_timeout)
        except BridgeError as err:
            flag = "--datalink-loss-timeout" if "timeout" in str(err) else "--datalink-loss"
            return f"{flag}: {personality}: {str(err).split(': ', 1)[-1]}"
    return None


def emulate_main(argv: list[str] | None = None) -> int:
    args = emulate_parser().parse_args(argv)
    problem = _emulate_args_error(args)
    if problem is not None:
        return _fail(f"swarmcontrol-emulate: {problem}")
    configure_logging(f"vehicle{args.index}", args.log_level, args.log_file)
    if args.count > 1:
        children = []
        try:
            for i in range(args.index, args.index + args.count):
                cmd = [sys.executable, "-m", "pps_bridge", "emulate", "--count", "1", "--index", str(i),
                       "--personality", personality_of(args.personality, i), "--base-port", str(args.base_port),
                       "--host", args.host, "--speed", str(args.speed), "--physics-hz", str(args.physics_hz)]
                if args.lockstep:
                    cmd.append("--lockstep")
                cmd += ["--datalink-loss", args.datalink_loss]
                if args.signing_key:
                    cmd += ["--signing-key", args.signing_key]  # a path; the key itself never goes in argv
                if args.datalink_loss_timeout is not None:
                    cmd += ["--datalink-loss-timeout", str(args.datalink_loss_timeout)]
                if args.duration is not None:
                    cmd += ["--duration", str(args.duration)]
                children.append(subprocess.Popen(cmd))
            print(f"swarmcontrol-emulate: {args.count} vehicles, sending to {args.host}:{args.base_port}"
                  f"..{args.base_port + args.count - 1}", flush=True)
            stop = _stop_on_signals()
            while not stop.is_set() and any(c.poll() is None for c in children):
                time.sleep(0.2)
        finally:
            for c in children:
                if c.poll() is None:
                    c.terminate()
            for c in children:
                c.wait(timeout=5)
        return 0
    personality = personality_of(args.personality, args.index)
    if personality not in PERSONALITIES:
        return 2
    try:
        config = EmulatorConfig(index=args.index, personality=personality, speed=args.speed,
                                physics_hz=args.physics_hz, lockstep=args.lockstep,
                                datalink_loss_action=args.datalink_loss,
                                datalink_loss_timeout_s=args.datalink_loss_timeout)
    except BridgeError as err:
        print(f"swarmcontrol-emulate: {err}", file=sys.stderr)
        return 2
    target = (args.host, args.base_port + args.index)
    try:
        signing_key = _signing_key(args.signing_key)
    except BridgeError as err:
        print(f"swarmcontrol-emulate: {err}", file=sys.stderr)
        return 2
    try:
        link = MavlinkUdpLink(("0.0.0.0" if args.host != "127.0.0.1" else "127.0.0.1", args.local_port), target,
                              source_system=config.index + 1, source_component=1, signing_key=signing_key,
                              require_signing=signing_key is not None)
    except OSError as err:
        print(f"swarmcontrol-emulate: --local-port: {args.local_port} cannot be bound ({err.strerror}); allowed: "
              "a free UDP port, or 0 (any)", file=sys.stderr)
        return 2
    emulator = VehicleEmulator(config, link)
    if args.mute_heartbeat_after is not None:
        _mute_heartbeat(emulator, args.mute_heartbeat_after)
    stop = _stop_on_signals()
    log_event(log, logging.INFO, "vehicle_up", personality=personality, sends_to=f"{args.host}:"
              f"{args.base_port + args.index}", listens_on=emulator.link.local_address[1],
              signing="required" if signing_key else "off", datalink_loss=emulator.datalink_action())
    try:
        emulator.run(duration_s=args.duration, stop=stop.is_set)
    finally:
        emulator.close()
    log_event(log, logging.INFO, "vehicle_down", signal=stop.signal_name or None, mode=emulator.mode,
              landed=emulator.landed, signing_rejected=emulator.link.signing_rejected or None)
    return 0


def _mute_heartbeat(emulator: VehicleEmulator, after_airborne_s: float) -> None:
    """Fault injection: the vehicle's HEARTBEAT stops (everything else keeps working)."""
    original = emulator.heartbeat
    airborne_since: list[float] = []

    def heartbeat() -> None:
        if not emulator.landed and not airborne_since:
            airborne_since.append(time.monotonic())
        if airborne_since and time.monotonic() - airborne_since[0] > after_airborne_s:
            return
        original()

    emulator.heartbeat = heartbeat  # type: ignore[method-assign]


# --- the radio medium -----------------------------------------------------------------------------
def medium_main(argv: list[str] | None = None) -> int:
    from pps_bridge.medium import MediumConfig, RadioMedium

    p = argparse.ArgumentParser(prog="python -m pps_bridge medium", description="The simulated air of a swarm.")
    p.add_argument("--scenario", default="s5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--periods", type=int, default=30)
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--port", type=int, default=14740)
    p.add_argument("--results", default=None)
    p.add_argument("--message-size", type=int, default=64)
    p.add_argument("--join-timeout", type=float, default=180.0)
    p.add_argument("--settings-timeout", type=float, default=5.0,
                   help="wall seconds a period waits for the nodes' settings and samples")
    p.add_argument("--no-pace", action="store_true",
                   help="close a period as soon as every node reported (lockstep swarms), not after period/speed")
    _add_log_flags(p)
    args = p.parse_args(argv)
    bad = _port_error("medium", "--port", args.port)
    if bad:
        return _fail(bad)
    configure_logging("medium", args.log_level, args.log_file)
    stop = _stop_on_signals()
    medium = RadioMedium(MediumConfig(args.scenario, args.seed, args.periods, args.speed, ("127.0.0.1", args.port),
                                      join_timeout_s=args.join_timeout, results_path=args.results,
                                      settings_timeout_s=args.settings_timeout, paced=not args.no_pace,
                                      env_options={"message_size": args.message_size}))
    try:
        medium.serve(stop=stop.is_set)
    finally:
        if stop.is_set():
            log_event(log, logging.WARNING, "medium_stopped", signal=stop.signal_name, period=medium.period)
        medium.close()
    return 0


# --- swarmcontrol-demo ----------------------------------------------------------------------------
def demo_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmcontrol-demo",
                                description="A local swarm: N emulated vehicles + N PPS nodes + the radio medium.")
    p.add_argument("--scenario", default="s5")
    p.add_argument("--controller", default="swarmcontrol")
    p.add_argument("--periods", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--speed", type=float, default=4.0, help="flight time runs this many times faster than wall time")
    p.add_argument("--personality", default="mixed", choices=PERSONALITY_MIXES)
    p.add_argument("--base-port", type=int, default=None, help="default: a free block")
    p.add_argument("--peer-loss", type=float, default=0.0)
    p.add_argument("--compare", action="store_true", help="also run the pure simulation and compare")
    p.add_argument("--lockstep", action="store_true",
                   help="vehicle clocks driven by the nodes, periods flown step by step (the simulation's flight)")
    p.add_argument("--signing", action="store_true",
                   help="MAVLink 2 signing between each node and its vehicle (a random key per drone, passed "
                        f"in ${SIGNING_KEY_ENV})")
    p.add_argument("--out", default=None,
                   help="output folder: the medium's results, each node's status and one log per process "
                        "(default: a new temporary folder)")
    p.add_argument("--log-level", default="info", choices=LOG_LEVELS, help="every process's log level")
    args = p.parse_args(argv)
    bad = _demo_input_error(args)
    if bad:
        return _fail(f"swarmcontrol-demo: {bad}")
    configure_logging("demo", args.log_level)
    launch = SwarmLaunch(args.scenario, args.controller, args.periods, args.seed, args.speed, args.personality,
                         args.base_port, peer_loss=args.peer_loss, lockstep=args.lockstep, workdir=args.out,
                         log_level=args.log_level, signing=args.signing)

    def show(rec: dict[str, Any]) -> None:
        print(f"period {rec['period'] + 1:4d}  t={rec['time_s']:6.1f} s  network throughput "
              f"{rec['network_throughput_bps'] / 1e3:9.1f} kbit/s", flush=True)

    print(f"swarmcontrol-demo: {args.scenario}, {args.controller}, starting the medium, vehicles and nodes ...",
          flush=True)
    from pps_bridge.compare import tail_mean

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}

    def stopped(signum: int, _frame: Any) -> None:
        raise SwarmStopped(signal.Signals(signum).name)

    for sig in previous:
        signal.signal(sig, stopped)
    try:
        result = run_swarm(launch, on_period=show)
    except SwarmStopped as err:
        print(f"swarmcontrol-demo: stopped by {err}; every child stopped (logs in {launch.workdir})", file=sys.stderr)
        return 128 + int(signal.Signals[str(err)])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    bridge = tail_mean([p["network_throughput_bps"] for p in result["periods"]])
    print(f"bridge: network throughput ends at {bridge / 1e3:.1f} kbit/s (mean of the last 5 periods; "
          f"logs in {result['workdir']})")
    if args.compare:
        from pps_bridge.compare import pure_simulation

        sim = tail_mean(pure_simulation(args.scenario, args.controller, args.seed, args.periods,
                                        message_loss=args.peer_loss))
        print(f"pure simulation: ends at {sim / 1e3:.1f} kbit/s ({100 * (bridge - sim) / max(sim, 1e-9):+.1f} %)")
    return 0


def _demo_input_error(args: argparse.Namespace) -> str | None:
    """The first bad demo flag, as one line naming it and what it may be (checked before anything starts)."""
    import swarm_env

    names = tuple(swarm_env.scenarios.names())
    if args.scenario not in names:
        return f"--scenario: got {args.scenario!r}; allowed: {', '.join(names)}"
    if args.periods < 1:
        return f"--periods: got {args.periods}; allowed: an integer >= 1"
    if not (math.isfinite(args.speed) and args.speed > 0):
        return f"--speed: got {args.speed}; allowed: a finite number > 0"
    if not (math.isfinite(args.peer_loss) and 0.0 <= args.peer_loss < 1.0):
        return f"--peer-loss: got {args.peer_loss}; allowed: a fraction in [0, 1)"
    if args.base_port is not None:
        span = 201 + swarm_env.scenarios.get(args.scenario).num_nodes
        bad = _port_error("", "--base-port", args.base_port, span)
        if bad:
            return bad.lstrip(": ")
    return None


# --- per-drone peer key files ----------------------------------------------------------------------------
def keys_main(argv: list[str] | None = None) -> int:
    """Write one peer key file per drone (``node<i>.keys``, mode 0600) from the swarm key: each holds
    only what its drone needs, so no drone can pose as another."""
    from pps_bridge.peer import derive_peer_keys

    p = argparse.ArgumentParser(prog="python -m pps_bridge keys", description=keys_main.__doc__)
    p.add_argument("--swarm-key-file", default=None, help=f"the swarm key (else hex in ${KEY_ENV})")
    p.add_argument("--nodes", type=int, required=True, help="swarm size")
    p.add_argument("--out", required=True, help="folder for node0.keys ... node<n-1>.keys")
    args = p.parse_args(argv)
    if not 1 <= args.nodes <= 65535:
        return _fail(f"keys: --nodes: got {args.nodes}; allowed: an integer in [1, 65535]")
    try:
        key = _swarm_key(args.swarm_key_file)
        os.makedirs(args.out, exist_ok=True)
        for i in range(args.nodes):
            path = os.path.join(args.out, f"node{i}.keys")
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(derive_peer_keys(key, i, args.nodes).to_json() + "\n")
    except (ValueError, OSError) as err:
        return _fail(f"keys: {err}")
    print(f"keys: {args.nodes} peer key files in {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"node": node_main, "emulate": emulate_main, "medium": medium_main, "demo": demo_main,
                "keys": keys_main}
    if not argv or argv[0] not in commands:
        print(f"usage: python -m pps_bridge {{{','.join(commands)}}} ...", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])
