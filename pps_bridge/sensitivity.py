"""How far a controller's pure-simulation run moves when the free relays start a little elsewhere.

    python -m pps_bridge.sensitivity --scenario s5 --controller swarmcontrol --sigmas 1e-6 1e-4 1e-3 5e-3 2e-2

Why: a bridge run in real time starts and flies its relays millimetres to centimetres off the
simulation's; whether its end figure can match the simulation's depends on how much the
controller's own trajectory moves under such perturbations. Per sigma (m, horizontal, Gaussian, one
draw per seed) it prints the "ends at" figure (`tail_mean`) of each draw and the first period at
which the throughput leaves the unperturbed run's by more than 1 %.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np
from tqdm import tqdm

import swarm_env
from pps_bridge.compare import simulate, tail_mean
from pps_bridge.errors import bridge_error
from swarm_env.arguments import integer, number


def perturbed(scenario: swarm_env.Scenario, sigma_m: float, seed: int) -> swarm_env.Scenario:
    """The scenario with every free node's start moved by N(0, sigma²) in x and y."""
    rng = np.random.default_rng(seed)
    nodes = []
    for node in scenario.nodes:
        if node.movable:
            dx, dy = rng.normal(0.0, sigma_m, 2)
            x, y, z = node.position_m
            node = dataclasses.replace(node, position_m=(float(x + dx), float(y + dy), float(z)))
        nodes.append(node)
    return dataclasses.replace(scenario, nodes=tuple(nodes))


def sensitivity(scenario: str, controller: str, sigmas: list[float], draws: int, periods: int,
                seed: int = 0) -> list[dict[str, object]]:
    """Per sigma: each draw's end figure and first period off the unperturbed run by > 1 %."""
    for s in sigmas:
        if not (np.isfinite(s) and s >= 0):
            raise bridge_error("sigmas", s, "finite numbers >= 0 (m)")
    base = swarm_env.scenarios.get(scenario)
    reference = simulate(scenario, controller, seed, periods).network_throughput_bps()
    rows = []
    for sigma in tqdm(sigmas, desc="sigmas", disable=None):
        ends, leaves = [], []
        for draw in range(draws):
            run = simulate(perturbed(base, sigma, draw), controller, seed, periods).network_throughput_bps()
            off = np.abs(run - reference) > 0.01 * np.maximum(reference, 1e-9)
            ends.append(tail_mean(run))
            leaves.append(int(np.argmax(off)) + 1 if off.any() else None)
        rows.append({"sigma_m": sigma, "ends_bps": ends, "leaves_at_period": leaves})
    return [{"sigma_m": 0.0, "ends_bps": [tail_mean(reference)], "leaves_at_period": [None]}, *rows]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pps_bridge.sensitivity", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="s5")
    ap.add_argument("--controller", default="swarmcontrol")
    ap.add_argument("--sigmas", type=number(minimum=0, unit="m"), nargs="+", default=[1e-6, 1e-4, 1e-3, 5e-3, 2e-2],
                    help="start-position standard deviations of the free relays (m)")
    ap.add_argument("--draws", type=integer(1), default=6, help="perturbed runs per sigma")
    ap.add_argument("--periods", type=integer(1), default=30, help="control periods per run")
    ap.add_argument("--seed", type=integer(0, note="random seeds are non-negative"), default=0)
    args = ap.parse_args(argv)
    try:
        rows = sensitivity(args.scenario, args.controller, args.sigmas, args.draws, args.periods, args.seed)
    except ValueError as err:
        print(f"pps_bridge.sensitivity: {err}", file=sys.stderr)
        return 2
    print(f"{args.controller} on {args.scenario}, {args.periods} periods, seed {args.seed}")
    print("sigma (m)   ends at (kbit/s), per draw                     leaves the unperturbed run at period")
    for r in rows:
        ends = " ".join(f"{e / 1e3:6.1f}" for e in r["ends_bps"])
        leaves = " ".join("-" if p is None else str(p) for p in r["leaves_at_period"])
        print(f"{r['sigma_m']:9.0e}   {ends:45s}  {leaves}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
