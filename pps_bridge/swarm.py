"""Launching a whole local swarm: the radio medium, N emulated vehicles and N PPS nodes, one process each.

`run_swarm` is what ``swarmcontrol-demo`` and the end-to-end tests use. Every process gets its ports
from one ``base_port`` (vehicles at base + i, PX4 SITL's convention when base is 14540; peers at
base + 100 + i; the medium at base + 200), keys through the environment, never argv (the swarm key
stays in the launcher: each node gets only its own peer keys, ``PEER_KEYS_ENV``, and with
``signing`` each node/vehicle pair its own MAVLink signing key), runs this checkout's code
(``sys.executable -m pps_bridge``), logs to its own file in the workdir
(``medium.log``, ``vehicle<i>.log``, ``node<i>.log``; the launcher's own lines in ``demo.log``) and is
stopped in ``finally`` whatever happens, nodes first (SIGTERM: a node lands its vehicle and writes
its status), then the vehicles and the medium, SIGKILL for any child still running ``STOP_GRACE_S``
after its SIGTERM. Children run in their own session, so a Ctrl-C at the terminal reaches only the
launcher, which stops them in that order. Results come from the medium's
JSON file.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pps_bridge.errors import bridge_error
from pps_bridge.oplog import KeyValueFormatter, log_event

KEY_ENV = "SWARMCONTROL_SWARM_KEY"
SIGNING_KEY_ENV = "SWARMCONTROL_SIGNING_KEY"  # MAVLink 2 signing key (hex), node and vehicle
PEER_KEYS_ENV = "SWARMCONTROL_PEER_KEYS"  # one drone's own peer keys (JSON, `pps_bridge.peer.PeerKeys`)
PERSONALITY_MIXES = ("px4", "ardupilot", "mixed")
STOP_GRACE_S = 8.0  # children get this long after SIGTERM (a node lands and writes its status) before SIGKILL
log = logging.getLogger("pps_bridge.swarm")


class SwarmStopped(Exception):  # noqa: N818 - a stop, not an error
    """The launcher was told to stop (SIGTERM / SIGINT; the message is the signal's name)."""


def free_base_port(span: int = 220, tries: int = 50, seed: int | None = None) -> int:
    """A base port whose whole block [base, base + span) can be bound now (UDP, loopback)."""
    rng = random.Random(seed)
    for _ in range(tries):
        base = rng.randrange(20000, 60000 - span)
        socks = []
        try:
            for p in (base + k for k in range(span)):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free block of UDP ports found on 127.0.0.1")


@dataclass
class SwarmLaunch:
    scenario: str = "s5"
    controller: str = "best_response"
    periods: int = 20
    seed: int = 0
    speed: float = 4.0
    personality: str = "mixed"
    base_port: int | None = None
    message_size: int = 64
    peer_loss: float = 0.0
    timeout_s: float = 240.0
    policy_options: dict[str, Any] = field(default_factory=dict)
    extra_node_args: list[str] = field(default_factory=list)
    extra_emulator_args: dict[int, list[str]] = field(default_factory=dict)
    workdir: str | None = None
    # lockstep: the emulators' clocks driven by their nodes, each period flown step by step (the
    # simulation's trajectory); else real time, the emulated flight ``speed`` times faster than wall time
    lockstep: bool = False
    log_level: str = "info"  # every child's --log-level
    # the vehicles' datalink-loss failsafe (``swarmcontrol-emulate --datalink-loss``): a vehicle whose
    # companion died lands after COM_DL_LOSS_T / FS_GCS_TIMEOUT instead of hovering until its battery ends
    datalink_loss: str = "land"
    # MAVLink 2 signing between each node and its vehicle: a random key per drone, in each pair's
    # environment (``SIGNING_KEY_ENV``), so no drone's key opens another's link
    signing: bool = False

    def __post_init__(self) -> None:
        if self.personality not in PERSONALITY_MIXES:
            raise bridge_error("personality", self.personality, PERSONALITY_MIXES)
        if not isinstance(self.lockstep, bool):
            raise bridge_error("lockstep", self.lockstep, (True, False))


LOCKSTEP_SETTINGS_TIMEOUT_S = 60.0  # a lockstep period waits this long (wall) for a slow node's sample


def personality_of(mix: str, index: int) -> str:
    if mix == "mixed":
        return "px4" if index % 2 == 0 else "ardupilot"
    return mix


def _python(*args: str) -> list[str]:
    return [sys.executable, "-m", "pps_bridge", *args]


def run_swarm(launch: SwarmLaunch, on_period: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run the mission; returns the medium's results plus every node's status."""
    import swarm_env
    from pps_bridge.launch import physics_hz

    scenario = swarm_env.scenarios.get(launch.scenario)
    n = scenario.num_nodes
    hz = physics_hz(launch.message_size)  # the vehicles fly the simulation's flight model
    lock_medium = ["--no-pace", "--settings-timeout", str(LOCKSTEP_SETTINGS_TIMEOUT_S)] if launch.lockstep else []
    base = launch.base_port or free_base_port()
    medium_port = base + 200
    workdir = launch.workdir = launch.workdir or tempfile.mkdtemp(prefix="pps-swarm-")
    os.makedirs(workdir, exist_ok=True)
    results = os.path.join(workdir, "medium.json")
    from pps_bridge.peer import derive_peer_keys

    swarm_key = secrets.token_bytes(32)  # stays in the launcher: each node gets only its own peer keys
    env = {k: v for k, v in os.environ.items() if k not in (KEY_ENV, PEER_KEYS_ENV, SIGNING_KEY_ENV)}
    env["PYTHONUNBUFFERED"] = "1"
    procs: list[subprocess.Popen] = []
    names: list[str] = []
    logs = []
    own_log = logging.FileHandler(os.path.join(workdir, "demo.log"))
    own_log.setFormatter(KeyValueFormatter("demo"))
    own_log.setLevel(launch.log_level.upper())
    package_log = logging.getLogger("pps_bridge")
    package_log.addHandler(own_log)
    old_level = package_log.level
    if package_log.getEffectiveLevel() > own_log.level:
        package_log.setLevel(own_log.level)
    level = ["--log-level", launch.log_level]

    signing_keys = {i: secrets.token_hex(32) for i in range(n)} if launch.signing else {}

    def spawn(name: str, cmd: list[str], drone: int | None = None, peer_keys: bool = False) -> None:
        out = open(os.path.join(workdir, f"{name}.log"), "w")  # noqa: SIM115 - closed in finally
        logs.append(out)
        child_env = {**env, SIGNING_KEY_ENV: signing_keys[drone]} if drone in signing_keys else dict(env)
        if peer_keys and drone is not None:
            child_env[PEER_KEYS_ENV] = derive_peer_keys(swarm_key, drone, n).to_json()
        procs.append(subprocess.Popen([*cmd, *level], stdout=out, stderr=subprocess.STDOUT, env=child_env,
                                      start_new_session=True))
        names.append(name)
        log_event(log, logging.INFO, "child_started", child=name, pid=procs[-1].pid)

    try:
        spawn("medium", _python("medium", "--scenario", launch.scenario, "--seed", str(launch.seed),
                                "--periods", str(launch.periods), "--speed", str(launch.speed),
                                "--port", str(medium_port), "--results", results,
                                "--message-size", str(launch.message_size), *lock_medium))
        for i, node in enumerate(scenario.nodes):
            if node.static:
                continue
            spawn(f"vehicle{i}", _python("emulate", "--index", str(i), "--count", "1",
                                         "--personality", personality_of(launch.personality, i),
                                         "--base-port", str(base), "--speed", str(launch.speed),
                                         "--physics-hz", str(hz), *(["--lockstep"] if launch.lockstep else []),
                                         "--datalink-loss", launch.datalink_loss,
                                         *launch.extra_emulator_args.get(i, [])), drone=i)
        node_procs = []
        for i, node in enumerate(scenario.nodes):
            connection = "none" if node.static else f"udpin:127.0.0.1:{base + i}"
            opts = ["--policy-options", json.dumps(launch.policy_options)] if launch.policy_options else []
            spawn(f"node{i}", _python("node", "--scenario", launch.scenario, "--agent", str(i),
                                      "--controller", launch.controller, "--connection", connection,
                                      "--peer-base-port", str(base + 100), "--num-peers", str(n),
                                      "--medium", f"127.0.0.1:{medium_port}", "--seed", str(launch.seed),
                                      "--message-size", str(launch.message_size), "--peer-loss", str(launch.peer_loss),
                                      "--status-file", os.path.join(workdir, f"node{i}.json"),
                                      "--time-scale", str(launch.speed), *opts,
                                      *(["--lockstep"] if launch.lockstep else []),
                                      *launch.extra_node_args), drone=i, peer_keys=True)
            node_procs.append(procs[-1])
        deadline = time.monotonic() + launch.timeout_s
        seen = 0
        data: dict[str, Any] = {}
        while time.monotonic() < deadline:
            if procs[0].poll() is not None and procs[0].returncode != 0:
                raise RuntimeError(f"radio medium exited with {procs[0].returncode}; see {workdir}/medium.log")
            if os.path.exists(results):
                with open(results) as f:
                    data = json.load(f)
                for rec in data["periods"][seen:]:
                    if on_period:
                        on_period(rec)
                seen = len(data["periods"])
                if data.get("done"):
                    break
            time.sleep(0.1)
        else:
            raise TimeoutError(f"swarm: {launch.periods} periods not done in {launch.timeout_s} s; logs in {workdir}")
        # let the nodes land and write their status files
        node_deadline = time.monotonic() + 30.0
        for p in node_procs:
            try:
                p.wait(timeout=max(0.1, node_deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                break
        data["nodes"] = {}
        for i in range(n):
            path = os.path.join(workdir, f"node{i}.json")
            if os.path.exists(path):
                with open(path) as f:
                    data["nodes"][i] = json.load(f)
        data["workdir"] = workdir
        return data
    finally:
        nodes = [k for k, name in enumerate(names) if name.startswith("node")]
        stop_children([procs[k] for k in nodes], [names[k] for k in nodes])  # they land their vehicles first
        stop_children([p for k, p in enumerate(procs) if k not in nodes], [n for k, n in enumerate(names)
                                                                          if k not in nodes])
        for out in logs:
            out.close()
        package_log.removeHandler(own_log)
        package_log.setLevel(old_level)
        own_log.close()


def stop_children(procs: list[subprocess.Popen], names: list[str], grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM every child still running, then SIGKILL those still running ``grace_s`` later."""
    running = [(p, n) for p, n in zip(procs, names, strict=True) if p.poll() is None]
    for p, _ in running:
        with contextlib.suppress(ProcessLookupError):
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p, name in running:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
            log_event(log, logging.INFO, "child_stopped", child=name, rc=p.returncode)
        except subprocess.TimeoutExpired:
            p.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=5)
            log_event(log, logging.WARNING, "child_killed", child=name, after_s=grace_s)


def run_swarm_threads(launch: SwarmLaunch) -> dict[str, Any]:
    """The same mission in this process: the medium, N emulators and N nodes as threads.

    The code paths are those of `run_swarm` except the process boundaries (a quick check; the
    emulated autopilots and the nodes still talk MAVLink 2, peer UDP and medium UDP on loopback).
    """
    import threading

    import swarm_env
    from pps_bridge.emulator import EmulatorConfig, EmulatorThread
    from pps_bridge.launch import NodeOptions, build_node, fly_to_start, physics_hz
    from pps_bridge.medium import MediumConfig, RadioMedium
    from pps_bridge.peer import derive_peer_keys

    scenario = swarm_env.scenarios.get(launch.scenario)
    n = scenario.num_nodes
    hz = physics_hz(launch.message_size)
    medium = RadioMedium(MediumConfig(launch.scenario, launch.seed, launch.periods, launch.speed,
                                      join_timeout_s=launch.timeout_s,
                                      env_options={"message_size": launch.message_size}, paced=not launch.lockstep,
                                      settings_timeout_s=LOCKSTEP_SETTINGS_TIMEOUT_S if launch.lockstep else 5.0))
    base = launch.base_port or free_base_port(span=n + 1)
    key = secrets.token_bytes(32)
    stop = threading.Event()
    nodes, emulators, threads = [], [], []
    errors: list[BaseException] = []

    def fly(node, start_m) -> None:
        try:
            fly_to_start(node, start_m, stop)
            while not stop.is_set() and not node.finished:
                node.poll_once(0.005)
            node.shutdown()
        except BaseException as err:  # reported by the caller
            errors.append(err)

    try:
        for i, nd in enumerate(scenario.nodes):
            options = NodeOptions(scenario=launch.scenario, agent=i, controller=launch.controller,
                                  policy_options=dict(launch.policy_options),
                                  connection="none" if nd.static else "udpin:127.0.0.1:0",
                                  peer_keys=derive_peer_keys(key, i, n),
                                  peer_base_port=base, num_peers=n, peer_loss=launch.peer_loss,
                                  medium=medium.address, message_size=launch.message_size, seed=launch.seed,
                                  lockstep=launch.lockstep)
            options.time_scale = launch.speed
            node, start_m = build_node(options)
            nodes.append(node)
            if node.driver is not None:
                config = EmulatorConfig(index=i, personality=personality_of(launch.personality, i),
                                        speed=launch.speed, physics_hz=hz, lockstep=launch.lockstep,
                                        datalink_loss_action=launch.datalink_loss)
                emulators.append(EmulatorThread(config, node.driver.link.local_address[1]).start())
            threads.append(threading.Thread(target=fly, args=(node, start_m), daemon=True))
        for t in threads:
            t.start()
        medium.serve()
        for t in threads:
            t.join(timeout=10)
        if errors:
            raise RuntimeError(f"a node failed: {errors[0]!r}") from errors[0]
        return {"periods": medium.history, "nodes": {i: node.status() for i, node in enumerate(nodes)}}
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5)
        for node in nodes:
            node.close()
        for emu in emulators:
            emu.stop()
        medium.close()
