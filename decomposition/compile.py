"""``compile_directive(directive, scenario)``: the Control Framework's pipeline in one call.

directive → validate → NCP (symbolic, indexed) → decomposition (symbolic, cached per directive)
→ index sets of the scenario (numpy) → `ControlProgram` (template now; instances, coupling graph
and per-node sub-problems lazily).
"""

from __future__ import annotations

import sympy.core.cache

from decomposition import decompose as _decompose_module
from decomposition import program as _program_module
from decomposition import template as _template_module
from decomposition.decompose import decompose
from decomposition.detection import IndexSets
from decomposition.directive import Directive
from decomposition.program import ControlProgram
from decomposition.state import NetworkState
from swarm_env.scenario import Scenario
from swarm_env.scenarios import get as get_scenario


def compile_directive(directive: Directive, scenario: Scenario | str, *, state: NetworkState | None = None,
                      seed: int = 0) -> ControlProgram:
    """Compile a directive for a scenario (a `Scenario` or a registered name).

    ``state`` gives the measured gains that define radio range and next-hop candidates; by default
    it is the scenario's initial state (shadowing drawn with ``seed``). Raises `DirectiveError`
    listing every problem of the directive.
    """
    scenario = get_scenario(scenario)
    directive.validate(scenario)
    dec = decompose(directive)
    state = NetworkState.from_scenario(scenario, seed=seed) if state is None else state
    sets = IndexSets.build(directive, scenario, state)
    return ControlProgram(directive, scenario, dec.ncp, dec, sets, state)


compile = compile_directive


def clear_symbolic_caches() -> None:
    """Forget everything the symbolic stages derived, so the next compile is *cold* (as for a directive
    this process has never seen): decompositions, role terms, gradient blocks, at-iterate families,
    printed and specialized bodies, and sympy's own expression cache."""
    _decompose_module._cached.cache_clear()
    _decompose_module.role_terms.cache_clear()
    _decompose_module.theta_gradient_blocks.cache_clear()
    _decompose_module._at_iterate.cache_clear()
    _decompose_module._proximal_part.cache_clear()
    _decompose_module.proximal.cache_clear()
    _decompose_module._ATOMS.clear()
    _program_module._BODIES.clear()
    _template_module.clear_caches()
    sympy.core.cache.clear_cache()
