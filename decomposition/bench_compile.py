"""Compile benchmark: directive -> every node program ready, for 8, 100 and 1000 nodes.

    python -m decomposition.bench_compile

Prints, per swarm size, the time of the network state (radio gains; done by the environment
anyway), the symbolic pipeline (validate, NCP, decomposition) on a cold and a warm cache, and the
index sets plus ``instantiate_all``. Targets: < 100 ms at 8 nodes, < 2 s at 1000 nodes.
"""

from __future__ import annotations

import time

from decomposition.compile import compile_directive
from decomposition.decompose import _cached, theta_gradient_blocks
from decomposition.directive import Directive
from decomposition.state import NetworkState
from swarm_env import scenarios

DIRECTIVE = Directive(objective="min_power", layers=("motion", "physical", "network"),
                      constraints={"min_sinr_db": 10.0})


def run_once(scenario, state, cold: bool) -> tuple[float, int]:
    if cold:
        _cached.cache_clear()
        theta_gradient_blocks.cache_clear()
    start = time.perf_counter()
    program = compile_directive(DIRECTIVE, scenario, state=state)
    programs = program.instantiate_all()
    return time.perf_counter() - start, len(programs)


def main() -> None:
    cases = [("s1", scenarios.get("s1")), ("swarm100", scenarios.swarm(100)), ("swarm1000", scenarios.swarm(1000))]
    print(f"{'scenario':>10} {'nodes':>6} {'state (s)':>10} {'cold (s)':>9} {'warm (s)':>9}")
    for name, scenario in cases:
        t0 = time.perf_counter()
        state = NetworkState.from_scenario(scenario)
        t_state = time.perf_counter() - t0
        cold, n = run_once(scenario, state, cold=True)
        warm = min(run_once(scenario, state, cold=False)[0] for _ in range(3))
        print(f"{name:>10} {n:>6} {t_state:>10.3f} {cold:>9.3f} {warm:>9.3f}")


if __name__ == "__main__":
    main()
