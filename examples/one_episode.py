"""One episode: SwarmControl flying the paper's Scenario 3 hall, its network throughput per period.

    python examples/one_episode.py --periods 20
"""

from __future__ import annotations

import argparse

import controllers
import swarm_env
from swarm_env.arguments import integer  # a bad value: one usage line, exit 2


def policies_for(controller: str, env: object) -> dict:
    """One policy per agent; SwarmControl and JOTP compile their node programs from the scenario."""
    options = {"scenario": env.scenario} if controller in ("swarmcontrol", "jotp") else {}
    return controllers.make_policies(controller, env, **options)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s3")
    parser.add_argument("--controller", default="swarmcontrol", choices=controllers.policy_names())
    parser.add_argument("--periods", type=integer(1), default=30, help="control periods of 1 s")
    args = parser.parse_args(argv)

    # SwarmControl and JOTP exchange prices in the neighbor messages: 34 floats are enough on s3
    # (a too small size is reported at reset with the size to use)
    env = swarm_env.parallel_env(args.scenario, physics="kinematic", max_periods=args.periods, message_size=34)
    policies = policies_for(args.controller, env)
    trace = controllers.run_episode(env, policies, seed=0)
    env.close()

    throughput = trace.network_throughput_bps()
    for period, bps in enumerate(throughput, start=1):
        print(f"period {period:3d}: {bps / 1e3:7.1f} kbit/s")
    last = throughput[-min(10, len(throughput)):]
    print(f"{args.controller} on {args.scenario}: {last.mean() / 1e3:.1f} kbit/s over the last {len(last)} periods")


if __name__ == "__main__":
    main()
