"""The Control Framework: operator directives -> Network Control Problem -> decomposed node programs.

    import decomposition, swarm_env
    d = decomposition.Directive(objective="min_power", layers=["motion", "physical", "network"],
                                constraints={"min_sinr_db": 5.0}, hold=["A", "B", "E"])
    program = decomposition.compile(d, swarm_env.scenarios.get("toy"))
    program.template                   # one node-independent program text, with keywords
    program.instantiate("A").text      # specialized for A's role
    solver = program.instantiate("A").solver()   # the node's numerical sub-problem solver

`solve_centralized` solves the same problem centrally (the reference for optimality gaps; on the
toy's single shared band two co-channel links into one receiver cannot both reach γ ≥ 0 dB, so
the 5 dB example compiles but is reported infeasible: use γ < 0 dB there);
`run_distributed` runs the node programs against each other, exchanging only messages.
"""

from decomposition.compile import compile_directive
from decomposition.directive import Directive, DirectiveError
from decomposition.program import ControlProgram, NodeProgram
from decomposition.reference import CentralizedSolution, InfeasibleDirectiveError, solve_centralized
from decomposition.roles import NodeRole
from decomposition.runtime import DistributedTrace, run_distributed
from decomposition.solvers import make_node_solver
from decomposition.state import LinkSet, NetworkState
from swarm_env.lazy import lazy_submodules

compile = compile_directive

__all__ = [
    "CentralizedSolution",
    "ControlProgram",
    "Directive",
    "DirectiveError",
    "DistributedTrace",
    "InfeasibleDirectiveError",
    "LinkSet",
    "NetworkState",
    "NodeProgram",
    "NodeRole",
    "compile",
    "compile_directive",
    "make_node_solver",
    "run_distributed",
    "solve_centralized",
]

# the other submodules (decomposition.<name>) are imported on first access
__getattr__, __dir__ = lazy_submodules(__name__, __path__, globals())
