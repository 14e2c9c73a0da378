"""JOTP: joint optimization of transport and physical layers on a static network (MATH.md §0, §4).

The WNOS-style baseline (Chiang, JSAC 2005: jointly optimal congestion and power control): the
max Σ_s log r_s program over source rates and transmit powers only, with the routes fixed to the
min-hop routes the network formed at start-up and every node hovering in place.

Per control period, at each node (the same node program SwarmControl runs for the directive
``max_log_rate`` over ``("physical", "transport")``, `decomposition.solvers.log_rate`):

* receiver of link l: λ_l ← λ_l·exp(a·clip(load_l/c_l − 1, −1, 1)), ψ_l = λ_l·SINR_l·∂c_l/∂SINR_l,
  m_l = ψ_l/I_l;
* transmitter i: p̂_i = Σ_{own l} ψ_l / Σ_{other l} m_l·ζ·G_{i,rx(l)}, y ← y + γ(ln p̂ − y) in y = ln p;
* source of s: r_s = clip(1/q_s, r_min, r_max), q_s = Σ_{l∈s} λ_l relayed hop by hop.

Messages: λ_l, ψ_l, m_l per incoming link (the in-link slots), the sender's power, sub-channel and
path prices, and the route trailer (next hop and carried rate per session) — the layout of
`controllers.swarmcontrol`. What JOTP never does: change a next hop or move.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import Action, Observation
from controllers.swarmcontrol import SwarmControlPolicy
from decomposition.directive import Directive
from swarm_env.environment.actions import MOTION_HOVER

JOTP_LAYERS = ("physical", "transport")
JOTP_DIRECTIVE = Directive(objective="max_log_rate", layers=JOTP_LAYERS)


class JOTPPolicy(SwarmControlPolicy):
    """Joint congestion and power control with fixed start-up routes and fixed positions."""

    scheme = "jotp"

    def __init__(self, scenario: Any = None, directive: Directive | None = None, **solver_options: Any) -> None:
        directive = JOTP_DIRECTIVE if directive is None else directive
        self._check(directive)
        super().__init__(directive=directive, scenario=scenario, **solver_options)

    @staticmethod
    def _check(directive: Directive) -> None:
        if directive.objective != "max_log_rate" or not set(directive.layers) <= set(JOTP_LAYERS):
            raise ValueError(f"directive: got {directive.objective!r} over {tuple(directive.layers)}; allowed for "
                             f"jotp: 'max_log_rate' over a subset of {JOTP_LAYERS} (routes and positions are fixed)")

    def set_directive(self, directive: Directive) -> None:
        self._check(directive)
        super().set_directive(directive)

    def act(self, observation: Observation) -> Action:
        action = super().act(observation)
        action["next_hop"] = self._routes.copy()  # the start-up min-hop routes, for the whole episode
        action["motion_mode"] = MOTION_HOVER
        action["velocity_mps"] = np.zeros(3, dtype=np.float32)
        if self._last is not None:
            self._last["next_hop"] = self._routes.copy()
        return action


__all__ = ["JOTP_DIRECTIVE", "JOTPPolicy"]
