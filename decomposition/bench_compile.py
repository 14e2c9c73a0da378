"""Compile benchmark: directive -> every node program ready, for 8, 100 and 1000 nodes (``--sizes``: other swarms).

    python -m decomposition.bench_compile

Prints, per swarm size, the time of the network state (radio gains; measured by the nodes anyway,
so not counted), then directive -> every node program ready (validate, NCP, decomposition, index
sets, ``instantiate_all``): *cold* with every symbolic cache cleared (`compile.clear_symbolic_caches`,
sympy's own expression cache included: a directive this process has never seen), *warm* with the
symbolic work cached (recompiling after a change of the scenario, the network state or the
directive's numbers, holds and fixed hops), and *recompile*: a directive with a different hold set
and speed limit. Then the cold figure of the rate directive (``max_log_rate``, physical +
transport) on s3. Targets: < 100 ms at 8 nodes, < 2 s at 1000 nodes. The s1 row's cold figure is
the first compile of the process, so it also carries sympy's one-time first-call costs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import replace

from decomposition.compile import clear_symbolic_caches, compile_directive
from decomposition.directive import Directive
from decomposition.state import NetworkState
from swarm_env import scenarios
from swarm_env.arguments import integer

DIRECTIVE = Directive(objective="min_power", layers=("motion", "physical", "network"),
                      constraints={"min_sinr_db": 10.0})
RATE_DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))
DEFAULT_SIZES = (100, 1000)


def run_once(scenario, state, cold: bool) -> tuple[float, int]:
    if cold:
        clear_symbolic_caches()
    start = time.perf_counter()
    program = compile_directive(DIRECTIVE, scenario, state=state)
    programs = program.instantiate_all()
    return time.perf_counter() - start, len(programs)


def recompile_once(scenario, state, speed_mps: float) -> float:
    changed = replace(DIRECTIVE, hold=scenario.node_ids[:2],
                      constraints={**DIRECTIVE.constraints, "max_speed_mps": speed_mps})
    start = time.perf_counter()
    compile_directive(changed, scenario, state=state).instantiate_all()
    return time.perf_counter() - start


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m decomposition.bench_compile",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=integer(2, note="drones"), nargs="+", default=list(DEFAULT_SIZES),
                        help="generated swarm sizes timed after s1, in drones (default "
                             f"{' '.join(map(str, DEFAULT_SIZES))}; each >= 2)")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """Parse the options (``--help`` and a bad option stop here, before any timing) and print the table."""
    parser = _parser()
    args = parser.parse_args(argv)
    cases = [("s1", scenarios.get("s1")), *((f"swarm{n}", scenarios.swarm(n)) for n in args.sizes)]
    print(f"{'scenario':>10} {'nodes':>6} {'state (s)':>10} {'cold (s)':>9} {'warm (s)':>9} {'recompile (s)':>14}")
    for name, scenario in cases:
        t0 = time.perf_counter()
        state = NetworkState.from_scenario(scenario)
        t_state = time.perf_counter() - t0
        cold, n = run_once(scenario, state, cold=True)
        warm = min(run_once(scenario, state, cold=False)[0] for _ in range(3))
        again = min(recompile_once(scenario, state, 0.5 + 0.1 * r) for r in range(3))
        print(f"{name:>10} {n:>6} {t_state:>10.3f} {cold:>9.3f} {warm:>9.3f} {again:>14.3f}")
    s3 = scenarios.get("s3")
    state = NetworkState.from_scenario(s3)
    clear_symbolic_caches()
    start = time.perf_counter()
    programs = compile_directive(RATE_DIRECTIVE, s3, state=state).instantiate_all()
    print(f"s3 ({len(programs)} nodes), {RATE_DIRECTIVE.objective} on {'+'.join(RATE_DIRECTIVE.layers)}: "
          f"cold {time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
