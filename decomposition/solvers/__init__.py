"""Numerical solvers of the decomposed node programs, one per (objective, layers) template.

``make_node_solver(directive_or_program, role, scenario, **options)`` returns the program node
``role.index`` runs; every program implements :class:`~decomposition.solvers.base.NodeSolver`.

* ``min_power`` (physical [+ network] [+ motion]): :class:`MinPowerSolver` — Foschini–Miljanic
  best response to the linearized SINR constraint, LP dual prices for routing and motion.
* ``max_log_rate`` / ``max_sum_rate`` (physical + transport): :class:`LogRateSolver` — congestion
  prices at receivers, interference-priced power steps, rates r_s = 1/q_s at sources.
"""

from __future__ import annotations

from typing import Any

from decomposition.directive import Directive
from decomposition.roles import NodeRole
from decomposition.solvers.base import (
    MessageLayout,
    NodeInputs,
    NodeSolution,
    NodeSolver,
    message_size,
)
from decomposition.solvers.log_rate import LogRateSolver
from decomposition.solvers.min_power import MinPowerSolver
from swarm_env.scenario import Scenario

__all__ = [
    "LogRateSolver",
    "MessageLayout",
    "MinPowerSolver",
    "NodeInputs",
    "NodeSolution",
    "NodeSolver",
    "make_node_solver",
    "message_size",
]


def _directive_of(program_or_directive: Any) -> Directive:
    if isinstance(program_or_directive, Directive):
        return program_or_directive
    directive = getattr(program_or_directive, "directive", None)
    if isinstance(directive, Directive):
        return directive
    raise TypeError(f"expected a Directive or a program with a .directive; got {type(program_or_directive).__name__}")


def make_node_solver(program_or_directive: Any, role: NodeRole, scenario: Scenario, **options: Any) -> NodeSolver:
    """The node program of ``role`` for the directive's objective and layers.

    ``options`` go to the solver's constructor (step sizes, gains; see each solver).
    """
    directive = _directive_of(program_or_directive)
    layout = MessageLayout(len(scenario.sessions), scenario.channel.num_channels)
    if directive.objective == "min_power":
        gamma_db = directive.constraint("min_sinr_db", role.node_id)
        if gamma_db is None:
            raise ValueError("min_power needs the constraint min_sinr_db")
        return MinPowerSolver(
            layout, scenario, role, min_sinr_db=float(gamma_db),
            optimizes_routing=directive.optimizes("network"),
            optimizes_motion=directive.optimizes("motion") and role.optimizes_location, **options)
    if directive.objective in ("max_log_rate", "max_sum_rate"):
        limits = {s: (scenario.sessions[s].min_rate_bps, scenario.sessions[s].max_rate_bps)
                  for s in role.optimizes_rate}
        return LogRateSolver(
            layout, scenario.channel, optimizes_power=role.optimizes_power and directive.optimizes("physical"),
            rate_sessions=tuple(role.optimizes_rate) if directive.optimizes("transport") else (),
            rate_limits_bps=limits, utility="log" if directive.objective == "max_log_rate" else "linear",
            **{"session_min_rates_bps": tuple(s.min_rate_bps for s in scenario.sessions), **options})
    raise ValueError(f"no node solver for objective {directive.objective!r}")
