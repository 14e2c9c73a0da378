"""A node's role in a compiled program: which of its variables it optimizes, which it takes as fixed.

`ControlProgram.instantiate(node_id)` produces one; the node solvers read it to know what to do.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class NodeRole:
    """What the template program becomes at one node (the paper's Fig. 4 discussion)."""

    node_id: str
    index: int
    role: str  # scenario role: source / relay / destination / ground
    optimizes_power: bool  # opt_var.phy
    optimizes_location: bool  # opt_var.loc; False: the node keeps HW.location
    optimizes_rate: tuple[int, ...] = ()  # sessions whose source rate r_s this node sets (opt_var.rate)
    next_hop_candidates: dict[int, tuple[int, ...]] = field(default_factory=dict)  # session -> candidates
    fixed_next_hop: dict[int, int] = field(default_factory=dict)  # session -> next hop (NET.destination...)
