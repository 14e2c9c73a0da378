"""Run one episode of a scenario with the environment's default behaviour and print what happened.

    python -m swarm_env --scenario s1 --physics kinematic --periods 60
    python -m swarm_env --list

Every node keeps its initial settings (min-hop routes, mid-range power, hover) and the sources'
rates follow AIMD, so this shows the uncontrolled network a controller starts from.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

import swarm_env
from swarm_env.environment.config import OBJECTIVES, PHYSICS
from swarm_env.errors import SwarmEnvError


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swarm_env", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s1", help="a registered name or a YAML/JSON file")
    parser.add_argument("--physics", default="kinematic", choices=PHYSICS)
    parser.add_argument("--objective", default="max_log_rate", choices=OBJECTIVES)
    parser.add_argument("--periods", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--render", type=Path, help="write a PNG of the final state here")
    parser.add_argument("--list", action="store_true", help="list the registered scenarios and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name in swarm_env.scenarios.names():
            print(f"{name:<10} {swarm_env.scenarios.describe(name).splitlines()[0]}")
        return 0
    if args.periods < 1:
        parser.error("--periods: must be >= 1")
    scenario = args.scenario
    if Path(scenario).suffix in (".yaml", ".yml", ".json"):
        scenario = swarm_env.Scenario.load(scenario)
    try:
        env = swarm_env.parallel_env(scenario, physics=args.physics, objective=args.objective,
                                     max_periods=args.periods, render_mode="rgb_array" if args.render else None)
    except SwarmEnvError as exc:
        parser.error(str(exc))
    env.reset(seed=args.seed)
    throughput = []
    for _ in tqdm(range(args.periods), desc=f"{env.scenario.name}/{args.physics}", unit="period"):
        env.step({a: env.keep_action(a) for a in env.agents})
        throughput.append(env.snapshot().session_throughput_bps)
    snap = env.snapshot()
    thr = np.array(throughput)
    print(f"\nscenario {env.scenario.name}: {env.scenario.num_nodes} nodes, {len(env.scenario.sessions)} sessions, "
          f"{args.periods} periods of {env.scenario.control_period_s:g} s")
    for s, sid in enumerate(snap.session_ids):
        path = snap.paths[s]
        route = " -> ".join(snap.node_ids[i] for i in path) if path else "(no route)"
        print(f"  {sid:<12} mean {thr[:, s].mean() / 1e3:7.1f} kbit/s   final {thr[-1, s] / 1e3:7.1f} kbit/s   {route}")
    print(f"  network      mean {thr.sum(axis=1).mean() / 1e3:7.1f} kbit/s   objective {snap.objective_value:.3f}")
    if args.render:
        import matplotlib.image

        matplotlib.image.imsave(args.render, env.render())
        print(f"  wrote {args.render}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
