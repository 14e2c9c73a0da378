"""The operator's directive: objective, layers to optimize, protocols, constraints, fixed variables.

    d = Directive(objective="min_power", layers=["motion", "physical", "network"],
                  constraints={"min_sinr_db": 5.0}, hold=["A", "B", "E"])

Constraints are network-wide values, or per node under ``constraints["nodes"][node_id]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

OBJECTIVE_TEMPLATES = ("max_log_rate", "min_power", "max_sum_rate")
LAYERS = ("motion", "physical", "network", "transport")
CONSTRAINT_NAMES = (
    "min_sinr_db", "min_rate_bps", "p_min_dbm", "p_max_dbm", "max_speed_mps", "min_altitude_m",
    "max_altitude_m", "geofence_min_m", "geofence_max_m", "min_separation_m",
)
DEFAULT_PROTOCOLS = {"routing": "single_path", "transport": "tcp", "mac": "fdm"}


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
