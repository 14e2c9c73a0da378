"""Scenarios as data: nodes, sessions, bounds, obstacles, channel parameters and time steps.

A `Scenario` is frozen and validated on construction, so every part of the package (environment,
controllers, decomposition, bridge) can trust it. It round-trips to plain dicts, YAML and JSON, so a
user's own scenario is a file, not code.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from swarm_env.errors import ScenarioError, field_error
from swarm_env.files import atomic_write_text
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario_files import located, parse_document

ROLES = ("source", "relay", "destination", "ground")
BOUNDS_KINDS = ("room", "open_sky")
SESSION_SOURCE_ROLES = ("source", "ground")
SESSION_DESTINATION_ROLES = ("destination", "ground")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _vector3(value: Any, path: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise field_error(path, value, "three finite numbers [x, y, z] in metres") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise field_error(path, value, "three finite numbers [x, y, z] in metres")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Node:
    """One radio node. Every node is an agent; ground nodes never move, hold-mode nodes hover."""

    id: str
    role: str
    position_m: tuple[float, float, float]
    hold: bool = False
    p_min_dbm: float = -20.0
    p_max_dbm: float = 10.0

    @property
    def static(self) -> bool:
        """Ground nodes are not aircraft: no flight dynamics at all."""
        return self.role == "ground"

    @property
    def movable(self) -> bool:
        return not (self.hold or self.static)


@dataclass(frozen=True)
class Session:
    """An end-to-end flow from a source node to a destination node, active in [start_s, stop_s)."""

    id: str
    source: str
    destination: str
    start_s: float = 0.0
    stop_s: float | None = None
    min_rate_bps: float = 1_000.0
    max_rate_bps: float = 250_000.0

    def active_at(self, time_s: float) -> bool:
        return time_s >= self.start_s and (self.stop_s is None or time_s < self.stop_s)


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned box that blocks flight and attenuates the radio links crossing it."""

    name: str
    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]
    loss_db: float | None = None  # None: the channel's default obstacle_loss_db


@dataclass(frozen=True)
class Bounds:
    """The room (walls) or the open-sky geofence that flying nodes must stay in."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]
    kind: str = "room"

    def contains(self, point: Sequence[float], tol_m: float = 1e-9) -> bool:
        p = np.asarray(point, dtype=float)
        return bool(np.all(p >= np.asarray(self.min_m) - tol_m) and np.all(p <= np.asarray(self.max_m) + tol_m))


@dataclass(frozen=True)
class FlightLimits:
    """Motion constraints shared by the flight backends and the controllers (MATH.md §1)."""

    max_speed_mps: float = 1.0
    max_accel_mps2: float = 2.0
    min_separation_m: float = 1.0
    # σ (m) of the Gaussian error, per axis, of where each aircraft starts (placed by hand), per seed
    start_jitter_m: float = 0.0


@dataclass(frozen=True)
class NetworkParams:
    """Data-plane settings: buffers and the default TCP-like source behaviour."""

    buffer_bits: float = 64 * 8192.0
    aimd_increase_bps: float = 5_000.0
    aimd_decrease_factor: float = 0.5
    initial_rate_bps: float = 20_000.0


SUB_BAND_RULES = ("hop_index",)


@dataclass(frozen=True)
class SubBandPlan:
    """The FDM channel plan (`swarm_env.network.channels`): a rule evaluated on the current routes,
    plus links pinned to a sub-band. ``pinned`` holds (transmitter id, receiver id, sub-band) triples;
    two pinned in-links of one receiver may not share a sub-band."""

    rule: str = "hop_index"
    pinned: tuple[tuple[str, str, int], ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A complete, validated description of one experiment's network and world."""

    name: str
    nodes: tuple[Node, ...]
    sessions: tuple[Session, ...]
    bounds: Bounds
    obstacles: tuple[Obstacle, ...] = ()
    channel: ChannelParams = field(default_factory=ChannelParams)
    flight: FlightLimits = field(default_factory=FlightLimits)
    network: NetworkParams = field(default_factory=NetworkParams)
    sub_band_plan: SubBandPlan = field(default_factory=SubBandPlan)
    control_period_s: float = 1.0
    max_periods: int = 120
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "sessions", tuple(self.sessions))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if isinstance(self.sub_band_plan, SubBandPlan):
            pinned = tuple(tuple(p) if isinstance(p, (list, tuple)) else p for p in self.sub_band_plan.pinned)
            object.__setattr__(self, "sub_band_plan", replace(self.sub_band_plan, pinned=pinned))
        validate_scenario(self)

    # --- convenient views -------------------------------------------------------------------
    # (cached on the frozen instance: the env asks for session endpoints every period)
    @cached_property
    def node_ids(self) -> tuple[str, ...]:
        return tuple(n.id for n in self.nodes)

    @property
    def num_nodes(self) -> int:
        return len(self.nodes)

    @cached_property
    def _node_index(self) -> dict[str, int]:
        index: dict[str, int] = {}
        for i, node_id in enumerate(self.node_ids):
            index.setdefault(node_id, i)  # the first, as tuple.index finds it
        return index

    def index_of(self, node_id: str) -> int:
        try:
            return self._node_index[node_id]
        except (KeyError, TypeError):
            raise field_error("node id", node_id, self.node_ids) from None

    def initial_positions_m(self) -> np.ndarray:
        return np.array([n.position_m for n in self.nodes], dtype=float)

    def session_endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Source and destination node indices, one entry per session."""
        src = np.array([self.index_of(s.source) for s in self.sessions], dtype=int)
        dst = np.array([self.index_of(s.destination) for s in self.sessions], dtype=int)
        return src, dst

    def power_limits_dbm(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([n.p_min_dbm for n in self.nodes], dtype=float),
            np.array([n.p_max_dbm for n in self.nodes], dtype=float),
        )

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boxes as (M,3) min corners, (M,3) max corners and (M,) NLOS loss in dB."""
        if not self.obstacles:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
        mins = np.array([o.min_m for o in self.obstacles], dtype=float)
        maxs = np.array([o.max_m for o in self.obstacles], dtype=float)
        loss = np.array(
            [self.channel.obstacle_loss_db if o.loss_db is None else o.loss_db for o in self.obstacles],
            dtype=float,
        )
        return mins, maxs, loss

    def pinned_sub_bands(self) -> dict[tuple[int, int], int]:
        """The plan's pinned links as (transmitter index, receiver index) -> sub-band."""
        return {(self.index_of(tx), self.index_of(rx)): int(band) for tx, rx, band in self.sub_band_plan.pinned}

    def with_changes(self, **changes: Any) -> Scenario:
        """A copy with some top-level fields replaced (validated again)."""
        return replace(self, **changes)

    # --- serialization ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "control_period_s": self.control_period_s,
            "max_periods": self.max_periods,
            "bounds": {"min_m": list(self.bounds.min_m), "max_m": list(self.bounds.max_m),
                       "kind": self.bounds.kind},
            "nodes": [
                {"id": n.id, "role": n.role, "position_m": list(n.position_m), "hold": n.hold,
                 "p_min_dbm": n.p_min_dbm, "p_max_dbm": n.p_max_dbm}
                for n in self.nodes
            ],
            "sessions": [
                {"id": s.id, "source": s.source, "destination": s.destination, "start_s": s.start_s,
                 "stop_s": s.stop_s, "min_rate_bps": s.min_rate_bps, "max_rate_bps": s.max_rate_bps}
                for s in self.sessions
            ],
            "obstacles": [
                {"name": o.name, "min_m": list(o.min_m), "max_m": list(o.max_m), "loss_db": o.loss_db}
                for o in self.obstacles
            ],
            "channel": self.channel.to_dict(),
            "flight": {f.name: getattr(self.flight, f.name) for f in fields(FlightLimits)},
            "network": {f.name: getattr(self.network, f.name) for f in fields(NetworkParams)},
            "sub_band_plan": {"rule": self.sub_band_plan.rule,
                              "pinned": [list(p) for p in self.sub_band_plan.pinned]},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        return _scenario_from_dict(data)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str, source: str | None = None) -> Scenario:
        """Parse YAML; any mistake raises `ScenarioError` naming ``source``, the line and the field."""
        return _from_document(text, "yaml", source)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_json(cls, text: str, source: str | None = None) -> Scenario:
        """Parse JSON; any mistake raises `ScenarioError` naming ``source``, the line and the field."""
        return _from_document(text, "json", source)

    def save(self, path: str | Path) -> None:
        """Write YAML (.yaml/.yml) or JSON (.json), atomically."""
        path = Path(path)
        atomic_write_text(path, self.to_json() if path.suffix == ".json" else self.to_yaml())

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        """Read a YAML or JSON (.json) file; an unreadable or bad file raises a one-line `ScenarioError`."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise ScenarioError(f"{path}: cannot read the scenario file ({reason}); allowed: a readable YAML "
                                "(.yaml, .yml) or JSON (.json) file") from None
        return _from_document(text, "json" if path.suffix == ".json" else "yaml", str(path))

    def __repr__(self) -> str:
        """One line (the dataclass repr of a 500-drone swarm ran to ~80 kB): what the scenario is, in counts."""
        roles = Counter(n.role for n in self.nodes)
        role_text = ", ".join(f"{roles[r]} {r}" for r in ROLES if roles[r])
        lo, hi = self.bounds.min_m, self.bounds.max_m
        return (f"<Scenario {self.name!r}: {self.num_nodes} nodes ({role_text}), {len(self.sessions)} sessions, "
                f"{len(self.obstacles)} obstacles, {self.bounds.kind} {_span(lo)}..{_span(hi)} m, "
                f"{_channel_summary(self.channel)}, {self.control_period_s:g} s periods>")


def _from_document(text: str, fmt: str, source: str | None) -> Scenario:
    data = parse_document(text, fmt, source)
    try:
        return _scenario_from_dict(data)
    except ScenarioError as exc:
        raise located(exc, text, source) from None


def _span(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in point) + ")"


def _channel_summary(ch: ChannelParams) -> str:
    """Carrier, bandwidth, channel count and MAC: the radio settings that tell scenarios apart."""
    text = f"{ch.carrier_hz / 1e9:g} GHz, {ch.bandwidth_hz / 1e3:g} kHz × {ch.num_channels} channel(s)"
    mac = getattr(ch, "mac", None)  # the MAC model, where the channel has one
    return f"{text}, mac {mac}" if mac else text


# --- validation ---------------------------------------------------------------------------------

def validate_scenario(sc: Scenario) -> None:
    """Raise ScenarioError naming the first bad field and the values it may take."""
    if not isinstance(sc.name, str) or not sc.name:
        raise field_error("name", sc.name, "a non-empty string")
    if not _finite(sc.control_period_s) or sc.control_period_s <= 0:
        raise field_error("control_period_s", sc.control_period_s, "a finite number of seconds > 0")
    if not isinstance(sc.max_periods, int) or isinstance(sc.max_periods, bool) or sc.max_periods < 1:
        raise field_error("max_periods", sc.max_periods, "an integer >= 1")
    if not isinstance(sc.channel, ChannelParams):
        raise field_error("channel", sc.channel, "a ChannelParams")
    sc.channel.validate("channel")
    _validate_bounds(sc.bounds)
    _validate_limits(sc.flight, sc.network)
    if len(sc.nodes) < 2:
        raise field_error("nodes", len(sc.nodes), "at least 2 nodes")
    seen: set[str] = set()
    for i, node in enumerate(sc.nodes):
        _validate_node(node, i, sc.bounds, seen)
    for j, obstacle in enumerate(sc.obstacles):
        _validate_obstacle(obstacle, j)
    _validate_sessions(sc)
    _validate_sub_band_plan(sc)


def _validate_sub_band_plan(sc: Scenario) -> None:
    plan = sc.sub_band_plan
    if not isinstance(plan, SubBandPlan):
        raise field_error("sub_band_plan", plan, "a SubBandPlan (rule, pinned)")
    if plan.rule not in SUB_BAND_RULES:
        raise field_error("sub_band_plan.rule", plan.rule, SUB_BAND_RULES)
    ids = sc.node_ids
    k = sc.channel.num_channels
    seen: dict[tuple[str, int], str] = {}
    for j, entry in enumerate(plan.pinned):
        path = f"sub_band_plan.pinned[{j}]"
        if not isinstance(entry, tuple) or len(entry) != 3:
            raise field_error(path, entry, "[transmitter id, receiver id, sub-band]")
        tx, rx, band = entry
        if tx not in ids:
            raise field_error(f"{path}.transmitter", tx, ids)
        if rx not in ids or rx == tx:
            raise field_error(f"{path}.receiver", rx, f"a node id other than the transmitter: {ids}")
        if not isinstance(band, int) or isinstance(band, bool) or not 0 <= band < k:
            raise field_error(f"{path}.sub_band", band, f"an integer in 0 .. {k - 1} (channel.num_channels = {k})")
        other = seen.get((rx, band))
        if other is not None and other != tx:
            raise field_error(
                f"{path}.sub_band", band,
                f"a sub-band other than {band}: {other} -> {rx} already uses it (two in-links of one receiver "
                "never share a sub-band)",
            )
        seen[(rx, band)] = tx


def _validate_bounds(b: Bounds) -> None:
    if b.kind not in BOUNDS_KINDS:
        raise field_error("bounds.kind", b.kind, BOUNDS_KINDS)
    lo = _vector3(b.min_m, "bounds.min_m")
    hi = _vector3(b.max_m, "bounds.max_m")
    if any(h <= low for low, h in zip(lo, hi, strict=True)):
        raise field_error("bounds.max_m", list(hi), f"every coordinate greater than bounds.min_m {list(lo)}")


def _validate_limits(fl: FlightLimits, net: NetworkParams) -> None:
    for name in ("max_speed_mps", "max_accel_mps2"):
        v = getattr(fl, name)
        if not _finite(v) or v <= 0:
            raise field_error(f"flight.{name}", v, "a finite number > 0")
    if not _finite(fl.min_separation_m) or fl.min_separation_m < 0:
        raise field_error("flight.min_separation_m", fl.min_separation_m, "a finite number >= 0")
    if not _finite(fl.start_jitter_m) or fl.start_jitter_m < 0:
        raise field_error("flight.start_jitter_m", fl.start_jitter_m, "a finite number of metres >= 0")
    for name in ("buffer_bits", "aimd_increase_bps", "initial_rate_bps"):
        v = getattr(net, name)
        if not _finite(v) or v <= 0:
            raise field_error(f"network.{name}", v, "a finite number > 0")
    if not _finite(net.aimd_decrease_factor) or not 0 < net.aimd_decrease_factor < 1:
        raise field_error("network.aimd_decrease_factor", net.aimd_decrease_factor, "a number in (0, 1)")


def _validate_node(node: Node, i: int, bounds: Bounds, seen: set[str]) -> None:
    path = f"nodes[{i}]"
    if not isinstance(node.id, str) or not node.id:
        raise field_error(f"{path}.id", node.id, "a non-empty string")
    if node.id in seen:
        raise field_error(f"{path}.id", node.id, "a node id not used by another node")
    seen.add(node.id)
    if node.role not in ROLES:
        raise field_error(f"{path}.role", node.role, ROLES)
    pos = _vector3(node.position_m, f"{path}.position_m")
    if not bounds.contains(pos):
        raise field_error(
            f"{path}.position_m", list(pos),
            f"a point inside the {bounds.kind} bounds {list(bounds.min_m)}..{list(bounds.max_m)}",
        )
    if not isinstance(node.hold, bool):
        raise field_error(f"{path}.hold", node.hold, (True, False))
    for name in ("p_min_dbm", "p_max_dbm"):
        if not _finite(getattr(node, name)):
            raise field_error(f"{path}.{name}", getattr(node, name), "a finite number (dBm)")
    if node.p_min_dbm > node.p_max_dbm:
        raise field_error(f"{path}.p_min_dbm", node.p_min_dbm, f"a value <= p_max_dbm ({node.p_max_dbm})")


def _validate_obstacle(ob: Obstacle, j: int) -> None:
    path = f"obstacles[{j}]"
    lo = _vector3(ob.min_m, f"{path}.min_m")
    hi = _vector3(ob.max_m, f"{path}.max_m")
    if any(h <= low for low, h in zip(lo, hi, strict=True)):
        raise field_error(f"{path}.max_m", list(hi), f"every coordinate greater than min_m {list(lo)}")
    if ob.loss_db is not None and (not _finite(ob.loss_db) or ob.loss_db < 0):
        raise field_error(f"{path}.loss_db", ob.loss_db, "null or a finite number of dB >= 0")


def _validate_sessions(sc: Scenario) -> None:
    if not sc.sessions:
        raise field_error("sessions", [], "at least one session")
    roles = {n.id: n.role for n in sc.nodes}
    ids: set[str] = set()
    for j, s in enumerate(sc.sessions):
        path = f"sessions[{j}]"
        if not isinstance(s.id, str) or not s.id or s.id in ids:
            raise field_error(f"{path}.id", s.id, "a non-empty string not used by another session")
        ids.add(s.id)
        if s.source not in roles:
            raise field_error(f"{path}.source", s.source, sorted(roles))
        if s.destination not in roles:
            raise field_error(f"{path}.destination", s.destination, sorted(roles))
        if s.source == s.destination:
            raise field_error(f"{path}.destination", s.destination, "a node other than the source")
        if roles[s.source] not in SESSION_SOURCE_ROLES:
            raise field_error(f"{path}.source", s.source, f"a node whose role is one of {SESSION_SOURCE_ROLES}")
        if roles[s.destination] not in SESSION_DESTINATION_ROLES:
            raise field_error(
                f"{path}.destination", s.destination,
                f"a node whose role is one of {SESSION_DESTINATION_ROLES}",
            )
        if not _finite(s.start_s) or s.start_s < 0:
            raise field_error(f"{path}.start_s", s.start_s, "a finite number of seconds >= 0")
        if s.stop_s is not None and (not _finite(s.stop_s) or s.stop_s <= s.start_s):
            raise field_error(f"{path}.stop_s", s.stop_s, f"null or a number of seconds > start_s ({s.start_s})")
        if not _finite(s.min_rate_bps) or s.min_rate_bps <= 0:
            raise field_error(f"{path}.min_rate_bps", s.min_rate_bps, "a finite number > 0")
        if not _finite(s.max_rate_bps) or s.max_rate_bps < s.min_rate_bps:
            raise field_error(f"{path}.max_rate_bps", s.max_rate_bps, f"a number >= min_rate_bps ({s.min_rate_bps})")


# --- parsing ------------------------------------------------------------------------------------

def _take(data: Mapping[str, Any], cls: type, path: str, required: Sequence[str]) -> dict[str, Any]:
    """Check keys of a mapping against a dataclass's fields; return a dict of its values."""
    if not isinstance(data, Mapping):
        raise field_error(path, data, f"a mapping with fields {[f.name for f in fields(cls)]}")
    known = [f.name for f in fields(cls)]
    for key in data:
        if key not in known:
            raise field_error(f"{path}.{key}", data[key], f"one of the fields {known}")
    for key in required:
        if key not in data:
            raise field_error(f"{path}.{key}", "<missing>", "a value (this field is required)")
    return dict(data)


def _scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    top = _take(data, Scenario, "scenario", ("name", "nodes", "sessions", "bounds"))
    b = _take(top["bounds"], Bounds, "bounds", ("min_m", "max_m"))
    bounds = Bounds(_vector3(b["min_m"], "bounds.min_m"), _vector3(b["max_m"], "bounds.max_m"),
                    b.get("kind", "room"))
    if not isinstance(top["nodes"], Sequence) or isinstance(top["nodes"], str):
        raise field_error("nodes", top["nodes"], "a list of nodes")
    nodes = []
    for i, nd in enumerate(top["nodes"]):
        d = _take(nd, Node, f"nodes[{i}]", ("id", "role", "position_m"))
        d["position_m"] = _vector3(d["position_m"], f"nodes[{i}].position_m")
        nodes.append(Node(**d))
    if not isinstance(top["sessions"], Sequence) or isinstance(top["sessions"], str):
        raise field_error("sessions", top["sessions"], "a list of sessions")
    sessions = [
        Session(**_take(sd, Session, f"sessions[{j}]", ("id", "source", "destination")))
        for j, sd in enumerate(top["sessions"])
    ]
    obstacles = []
    for j, od in enumerate(top.get("obstacles") or []):
        d = _take(od, Obstacle, f"obstacles[{j}]", ("name", "min_m", "max_m"))
        d["min_m"] = _vector3(d["min_m"], f"obstacles[{j}].min_m")
        d["max_m"] = _vector3(d["max_m"], f"obstacles[{j}].max_m")
        obstacles.append(Obstacle(**d))
    channel = ChannelParams.from_dict(dict(top.get("channel") or {}), "channel")
    flight = FlightLimits(**_take(top.get("flight") or {}, FlightLimits, "flight", ()))
    network = NetworkParams(**_take(top.get("network") or {}, NetworkParams, "network", ()))
    plan = _take(top.get("sub_band_plan") or {}, SubBandPlan, "sub_band_plan", ())
    pinned = plan.get("pinned") or []
    if not isinstance(pinned, Sequence) or isinstance(pinned, str):
        raise field_error("sub_band_plan.pinned", pinned, "a list of [transmitter id, receiver id, sub-band]")
    sub_band_plan = SubBandPlan(rule=plan.get("rule", "hop_index"),
                                pinned=tuple(tuple(p) if isinstance(p, list) else p for p in pinned))
    return Scenario(
        name=top["name"], nodes=tuple(nodes), sessions=tuple(sessions), bounds=bounds,
        obstacles=tuple(obstacles), channel=channel, flight=flight, network=network,
        sub_band_plan=sub_band_plan,
        control_period_s=top.get("control_period_s", 1.0), max_periods=top.get("max_periods", 120),
        description=top.get("description", ""),
    )
