"""The operator's directive: objective, layers to optimize, protocols, constraints, fixed variables.

    d = Directive(objective="min_power", layers=["motion", "physical", "network"],
                  constraints={"min_sinr_db": 5.0}, hold=["A", "B", "E"])

Constraints are network-wide values, or per node under ``constraints["nodes"][node_id]``.

The objective is a template name or a custom expression over the documented symbols
(`CUSTOM_SYMBOLS`), prefixed by ``maximize:`` or ``minimize:`` (a bare expression is minimized)::

    objective="maximize: Sum(log(r[s]), s) - 0.01*Sum(p[i], i)"

`validate(scenario)` collects every problem before raising one `DirectiveError` that lists each
with its field path and allowed values, so an operator fixes a file in one pass.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from swarm_env.errors import ScenarioError, field_error
from swarm_env.scenario import Scenario

OBJECTIVE_TEMPLATES = ("max_log_rate", "min_power", "max_sum_rate")
# "mac": the sub-band of each transmitter, a discrete choice made by the node's controller step
# (controllers.sub_bands) from its neighbors' per-band received power and interference prices, as
# routing's next hop is; the NCP has no continuous variable for it
LAYERS = ("motion", "mac", "physical", "network", "transport")
CONSTRAINT_NAMES = (
    "min_sinr_db", "min_rate_bps", "p_min_dbm", "p_max_dbm", "max_speed_mps", "min_altitude_m",
    "max_altitude_m", "geofence_min_m", "geofence_max_m", "min_separation_m",
)
DEFAULT_PROTOCOLS = {"routing": "single_path", "transport": "tcp", "mac": "fdm"}
PROTOCOL_CHOICES = {"routing": ("single_path",), "transport": ("tcp", "udp"), "mac": ("fdm",)}
# names a custom objective may use: indexed variables, indices, parameters and functions
CUSTOM_SYMBOLS = {
    "p": "transmit power p[i] (W), physical layer",
    "x": "next-hop indicator x[i, k], network layer",
    "r": "session rate r[s] (bit/s), transport layer",
    "pi": "location pi[i] (3-vector, m), motion layer",
    "G": "measured channel gain G[i, k]",
    "N": "measured noise power (W)",
    "W": "capacity bandwidth (Hz)",
    "gamma": "minimum SINR (linear)",
    "Gamma": "SINR gap of the capacity model (linear)",
    "i": "node index", "j": "node index", "k": "node index", "s": "session index",
}
CUSTOM_FUNCTIONS = ("Sum", "log", "log2", "exp", "sqrt", "Abs", "Min", "Max")
_FIELDS = ("objective", "layers", "protocols", "constraints", "hold", "fixed_next_hop")
_NONNEGATIVE = ("min_rate_bps", "max_speed_mps", "min_separation_m", "min_altitude_m", "max_altitude_m")


class DirectiveError(ScenarioError):
    """A directive does not fit the scenario; ``problems`` lists every (field, message) found."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        super().__init__(f"{len(self.problems)} problem(s) in the directive:\n  " + "\n  ".join(self.problems))


def split_objective(objective: str) -> tuple[str, str]:
    """(sense, expression) of a custom objective: 'maximize: e' / 'minimize: e' / bare 'e' (minimize)."""
    text = objective.strip()
    for sense in ("maximize", "minimize"):
        if text.startswith(sense + ":"):
            return sense, text[len(sense) + 1:].strip()
    return "minimize", text


def custom_objective_names(expression: str) -> list[str]:
    """Every name a custom expression uses (raises SyntaxError when it is not a Python expression)."""
    tree = ast.parse(expression, mode="eval")
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load,
                                 ast.Subscript, ast.Tuple, ast.Constant, ast.operator, ast.unaryop)):
            raise SyntaxError(f"{type(node).__name__} is not allowed in an objective expression")
    return [node.id for node in ast.walk(tree) if isinstance(node, ast.Name)]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Directive:
    """What the network operator asks for. Validation against a scenario: `validate`."""

    objective: str = "max_log_rate"
    layers: Sequence[str] = ("physical", "transport")
    protocols: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_PROTOCOLS))
    constraints: Mapping[str, Any] = field(default_factory=dict)
    hold: Sequence[str] = ()
    fixed_next_hop: Mapping[str, str] = field(default_factory=dict)  # node id -> next-hop node id

    def __post_init__(self) -> None:
        object.__setattr__(self, "layers", tuple(self.layers))
        object.__setattr__(self, "hold", tuple(self.hold))
        object.__setattr__(self, "protocols", {**DEFAULT_PROTOCOLS, **dict(self.protocols)})
        object.__setattr__(self, "constraints", dict(self.constraints))
        object.__setattr__(self, "fixed_next_hop", dict(self.fixed_next_hop))

    def optimizes(self, layer: str) -> bool:
        return layer in self.layers

    def constraint(self, name: str, node_id: str | None = None, default: Any = None) -> Any:
        """A constraint's value for a node: its own entry, else the network-wide one, else ``default``."""
        per_node = self.constraints.get("nodes", {})
        if node_id is not None and name in per_node.get(node_id, {}):
            return per_node[node_id][name]
        return self.constraints.get(name, default)

    @property
    def is_custom(self) -> bool:
        return self.objective not in OBJECTIVE_TEMPLATES

    # --- validation -----------------------------------------------------------------------------
    def problems(self, scenario: Scenario | None = None) -> list[str]:
        """Every problem found, each as 'field: got ...; allowed: ...' (empty when the directive is fine)."""
        out: list[str] = []

        def add(path: str, value: Any, allowed: Any) -> None:
            out.append(str(field_error(path, value, allowed)))

        self._check_objective(add)
        if self.objective == "min_power" and self.constraint("min_sinr_db") is None:
            add("constraints.min_sinr_db", "<missing>", "a number of dB: min_power minimizes power subject to "
                                                       "SINR >= γ, so it needs the minimum SINR γ")
        for idx, layer in enumerate(self.layers):
            if layer not in LAYERS:
                add(f"layers[{idx}]", layer, LAYERS)
        for key, value in self.protocols.items():
            if key not in PROTOCOL_CHOICES:
                add(f"protocols.{key}", value, f"one of the keys {list(PROTOCOL_CHOICES)}")
            elif value not in PROTOCOL_CHOICES[key]:
                add(f"protocols.{key}", value, PROTOCOL_CHOICES[key])
        node_ids = scenario.node_ids if scenario is not None else None
        self._check_constraints(self.constraints, "constraints", add)
        per_node = self.constraints.get("nodes", {})
        if not isinstance(per_node, Mapping):
            add("constraints.nodes", per_node, "a mapping node id -> constraints")
        else:
            for nid, values in per_node.items():
                if node_ids is not None and nid not in node_ids:
                    add(f"constraints.nodes.{nid}", nid, node_ids)
                if not isinstance(values, Mapping):
                    add(f"constraints.nodes.{nid}", values, f"a mapping with keys from {CONSTRAINT_NAMES}")
                else:
                    self._check_constraints(values, f"constraints.nodes.{nid}", add)
        if scenario is not None:
            self._check_against_scenario(scenario, add)
        for idx, nid in enumerate(self.hold):
            if node_ids is not None and nid not in node_ids:
                add(f"hold[{idx}]", nid, node_ids)
        for nid, nxt in self.fixed_next_hop.items():
            if node_ids is not None and nid not in node_ids:
                add(f"fixed_next_hop.{nid}", nid, node_ids)
            if nid == nxt:
                add(f"fixed_next_hop.{nid}", nxt, "a node other than the node itself")
            elif node_ids is not None and nxt not in node_ids:
                add(f"fixed_next_hop.{nid}", nxt, node_ids)
        return out

    def validate(self, scenario: Scenario | None = None) -> Directive:
        """Raise one DirectiveError listing every problem; return self when there is none."""
        found = self.problems(scenario)
        if found:
            raise DirectiveError(found)
        return self

    def _check_objective(self, add) -> None:
        if not isinstance(self.objective, str) or not self.objective.strip():
            add("objective", self.objective, f"{OBJECTIVE_TEMPLATES} or a custom expression")
            return
        if not self.is_custom:
            return
        _, expression = split_objective(self.objective)
        allowed = sorted(CUSTOM_SYMBOLS) + list(CUSTOM_FUNCTIONS)
        try:
            names = custom_objective_names(expression)
        except SyntaxError as exc:
            add("objective", self.objective,
                f"one of {OBJECTIVE_TEMPLATES}, or a custom expression ({exc.msg}) over the symbols {allowed}")
            return
        for name in dict.fromkeys(names):
            if name not in CUSTOM_SYMBOLS and name not in CUSTOM_FUNCTIONS:
                add("objective", name, f"a template {OBJECTIVE_TEMPLATES}, or an expression over the symbols "
                                       f"{allowed} (unknown symbol {name!r})")

    def _check_against_scenario(self, scenario: Scenario, add) -> None:
        """Bounds that are fine alone but clash with the scenario's own node and session limits."""
        for node in scenario.nodes:
            lo, hi = self.constraint("p_min_dbm", node.id, node.p_min_dbm), self.constraint("p_max_dbm", node.id,
                                                                                            node.p_max_dbm)
            if _is_number(lo) and _is_number(hi) and lo > hi:
                mine = self.constraints.get("nodes", {}).get(node.id, {})
                if "p_min_dbm" in mine or ("p_min_dbm" in self.constraints and "p_max_dbm" not in mine):
                    path = f"constraints.nodes.{node.id}.p_min_dbm" if "p_min_dbm" in mine else "constraints.p_min_dbm"
                    add(path, lo, f"a value <= node {node.id}'s p_max_dbm ({hi})")
                else:
                    path = f"constraints.nodes.{node.id}.p_max_dbm" if "p_max_dbm" in mine else "constraints.p_max_dbm"
                    add(path, hi, f"a value >= node {node.id}'s p_min_dbm ({lo})")
                if path.startswith("constraints.p_"):
                    break  # a network-wide bound: one report, not one per node
        floor = self.constraints.get("min_rate_bps")
        if _is_number(floor):
            for sess in scenario.sessions:
                if floor > sess.max_rate_bps:
                    add("constraints.min_rate_bps", floor, f"a value <= session {sess.id}'s max_rate_bps "
                                                           f"({sess.max_rate_bps})")
                    break

    @staticmethod
    def _check_constraints(values: Mapping[str, Any], path: str, add) -> None:
        for name, value in values.items():
            if name == "nodes" and path == "constraints":
                continue
            if name not in CONSTRAINT_NAMES:
                add(f"{path}.{name}", value, CONSTRAINT_NAMES)
                continue
            if name.startswith("geofence"):
                if not (isinstance(value, Sequence) and len(value) == 3 and all(_is_number(v) for v in value)):
                    add(f"{path}.{name}", value, "three finite numbers [x, y, z] in metres")
                continue
            if not _is_number(value):
                add(f"{path}.{name}", value, "a finite number")
            elif name in _NONNEGATIVE and value < 0:
                add(f"{path}.{name}", value, "a finite number >= 0")
        lo, hi = values.get("p_min_dbm"), values.get("p_max_dbm")
        if _is_number(lo) and _is_number(hi) and lo > hi:
            add(f"{path}.p_min_dbm", lo, f"a value <= p_max_dbm ({hi})")
        lo, hi = values.get("min_altitude_m"), values.get("max_altitude_m")
        if _is_number(lo) and _is_number(hi) and lo > hi:
            add(f"{path}.min_altitude_m", lo, f"a value <= max_altitude_m ({hi})")
        lo, hi = values.get("geofence_min_m"), values.get("geofence_max_m")
        if (isinstance(lo, Sequence) and isinstance(hi, Sequence) and len(lo) == len(hi) == 3
                and all(_is_number(v) for v in (*lo, *hi)) and any(a >= b for a, b in zip(lo, hi, strict=True))):
            add(f"{path}.geofence_max_m", list(hi), f"every coordinate greater than geofence_min_m {list(lo)}")

    # --- serialization --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "objective": self.objective,
            "layers": list(self.layers),
            "protocols": dict(self.protocols),
            "constraints": _plain(self.constraints),
            "hold": list(self.hold),
            "fixed_next_hop": dict(self.fixed_next_hop),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Directive:
        """Build from a mapping; unknown keys are a DirectiveError naming them and the known fields."""
        if not isinstance(data, Mapping):
            raise DirectiveError([str(field_error("directive", data, f"a mapping with fields {list(_FIELDS)}"))])
        unknown = [str(field_error(f"directive.{k}", data[k], list(_FIELDS))) for k in data if k not in _FIELDS]
        if unknown:
            raise DirectiveError(unknown)
        kwargs = dict(data)
        for key in ("layers", "hold"):
            if key in kwargs and (isinstance(kwargs[key], str) or not isinstance(kwargs[key], Sequence)):
                raise DirectiveError([str(field_error(key, kwargs[key], "a list of names"))])
        for key in ("protocols", "constraints", "fixed_next_hop"):
            if key in kwargs and not isinstance(kwargs[key], Mapping):
                raise DirectiveError([str(field_error(key, kwargs[key], "a mapping"))])
        return cls(**kwargs)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str) -> Directive:
        return cls.from_dict(yaml.safe_load(text) or {})

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_yaml())

    @classmethod
    def load(cls, path: str | Path) -> Directive:
        return cls.from_yaml(Path(path).read_text())


def _plain(value: Any) -> Any:
    """Mappings and sequences as dicts and lists, so YAML writes no Python tags."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
