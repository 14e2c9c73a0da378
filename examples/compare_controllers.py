"""Two controllers on the same scenario and seed, side by side: the mean throughput of each.

    python examples/compare_controllers.py --scenario s1 --periods 30 swarmcontrol best_response

For the paper's full comparison (every scenario, scheme and seed, with a report) use `swarmcontrol`.
"""

from __future__ import annotations

import argparse

import numpy as np

import controllers
import swarm_env
from swarm_env.arguments import integer  # a bad value: one usage line, exit 2


def policies_for(controller: str, env: object) -> dict:
    """One policy per agent; SwarmControl and JOTP compile their node programs from the scenario."""
    options = {"scenario": env.scenario} if controller in ("swarmcontrol", "jotp") else {}
    return controllers.make_policies(controller, env, **options)


def mean_throughput_bps(scenario: str, controller: str, periods: int, seed: int) -> tuple[float, float]:
    """(mean network throughput over the last third of the episode, total tx power at the end) for one run."""
    env = swarm_env.parallel_env(scenario, physics="kinematic", max_periods=periods, message_size=64)
    policies = policies_for(controller, env)
    trace = controllers.run_episode(env, policies, seed=seed)
    env.close()
    throughput = trace.network_throughput_bps()
    tail = throughput[-max(1, len(throughput) // 3):]
    return float(np.mean(tail)), float(np.sum(trace.snapshots[-1].tx_power_w))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("controllers", nargs="*", default=["swarmcontrol", "best_response"])
    parser.add_argument("--scenario", default="s1")
    parser.add_argument("--periods", type=integer(1), default=30)
    parser.add_argument("--seed", type=integer(0), default=0)
    args = parser.parse_args(argv)

    results = {c: mean_throughput_bps(args.scenario, c, args.periods, args.seed) for c in args.controllers}
    print(f"{args.scenario}, {args.periods} periods, seed {args.seed}")
    print(f"{'controller':<14} {'throughput (kbit/s)':>20} {'tx power (mW)':>14}")
    for c, (bps, watts) in results.items():
        print(f"{c:<14} {bps / 1e3:>20.1f} {watts * 1e3:>14.1f}")
    best = max(results, key=lambda c: results[c][0])
    print(f"best: {best}")


if __name__ == "__main__":
    main()
