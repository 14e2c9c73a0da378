"""``compile_directive(directive, scenario)``: the Control Framework's pipeline in one call.

directive → validate → NCP (symbolic, indexed) → decomposition (symbolic, cached per directive)
→ index sets of the scenario (numpy) → `ControlProgram` (template now; instances, coupling graph
and per-node sub-problems lazily).
"""

from __future__ import annotations

import json
from collections import OrderedDict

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
    key = None
    if state is None:  # the scenario's initial state: the same program for every node that compiles it
        key = (id(scenario), json.dumps(directive.to_dict(), sort_keys=True, default=str), int(seed))
        hit = _PROGRAMS.get(key)
        if hit is not None and hit[0] is scenario:
            _PROGRAMS.move_to_end(key)
            return hit[1]  # validated when it was compiled
    directive.validate(scenario)
    dec = decompose(directive)
    state = NetworkState.from_scenario(scenario, seed=seed) if state is None else state
    sets = IndexSets.build(directive, scenario, state)
    program = ControlProgram(directive, scenario, dec.ncp, dec, sets, state)
    if key is not None:
        # the scenario object is kept with its program, so its id cannot be reused while cached
        _PROGRAMS[key] = (scenario, program)
        while len(_PROGRAMS) > PROGRAM_CACHE_SIZE:
            _PROGRAMS.popitem(last=False)
    return program


# compiled programs by (scenario object, directive, seed): every node of a swarm compiles the same
# directive for the same scenario at reset (N compiles of the scenario-wide index sets, O(N²) in all:
# 49 s of SwarmControl's 50 s setup at 500 drones); a ControlProgram is not changed after it is built
PROGRAM_CACHE_SIZE = 16
_PROGRAMS: OrderedDict[tuple, tuple[Scenario, ControlProgram]] = OrderedDict()


compile = compile_directive


def clear_symbolic_caches() -> None:
    """Forget everything the symbolic stages derived, so the next compile is *cold* (as for a directive
    this process has never seen): decompositions, role terms, gradient blocks, at-iterate families,
    printed and specialized bodies, and sympy's own expression cache."""
    _PROGRAMS.clear()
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
