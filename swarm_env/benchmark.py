"""Speed of the environment: env steps/s and real-time factor per backend and swarm size, and the radio.

    python -m swarm_env.benchmark                 # 8, 32, 128 drones on both backends + radio at 1 000 nodes
    python -m swarm_env.benchmark --sizes 8 --backends pybullet --periods 20

The real-time factor is simulated seconds per wall-clock second of `env.step` (one control period
per step, 240 Hz physics inside for `pybullet`). Relays fly (velocity setpoints) while sources and
destinations hold, so the physics is not idle. The issue's reference figures for gym-pybullet-drones'
CtrlAviary (240 Hz physics, 48 Hz control, on this kind of machine) are printed beside ours.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

import swarm_env
from swarm_env.arguments import integer
from swarm_env.benchmarking import target_mark, with_target
from swarm_env.scenario import Scenario

REFERENCE_CTRLAVIARY_RTF = {1: 22.0, 8: 3.1, 32: 0.8}
TARGET_PYBULLET_RTF = {8: 30.0, 32: 8.0}
TARGET_RADIO_MS_1000 = 20.0


def scenario_for(num_drones: int) -> Scenario:
    """s5 (the paper's 8-drone flight) for 8 drones, a generated grid swarm otherwise."""
    if num_drones == 8:
        return swarm_env.scenarios.get("s5")
    return swarm_env.scenarios.swarm(num_drones)


def time_env(physics: str, num_drones: int, periods: int, seed: int = 0) -> dict[str, float]:
    """Wall time of ``periods`` env steps with flying relays; returns steps/s and real-time factor."""
    sc = scenario_for(num_drones)
    env = swarm_env.parallel_env(sc, physics=physics, max_periods=periods + 1)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = {a: env.keep_action(a) for a in env.agents}
    vmax = sc.flight.max_speed_mps
    for a in env.agents:
        actions[a]["motion_mode"] = 1
    wall = 0.0
    for _ in range(periods):
        for a in env.agents:
            actions[a]["velocity_mps"] = rng.uniform(-vmax, vmax, 3).astype(np.float32)
        start = time.perf_counter()
        env.step(actions)
        wall += time.perf_counter() - start
    env.close()
    sim_s = periods * sc.control_period_s
    return {"steps_per_s": periods / wall, "real_time_factor": sim_s / wall, "wall_s": wall}


def time_radio(num_nodes: int, num_obstacles: int) -> float:
    from swarm_env.radio.benchmark import time_radio_update

    return time_radio_update(num_nodes, num_obstacles=num_obstacles)


def format_env_rows(rows: Sequence[tuple[str, int, dict[str, float]]]) -> list[str]:
    """The environment table: one line per (backend, drones, `time_env` result), `MISSED` beside a
    real-time factor under its target."""
    lines = [f"{'backend':<10} {'drones':>6} {'steps/s':>10} {'real-time x':>12} {'target x':>9} {'CtrlAviary x':>13}"]
    for backend, n, r in rows:
        target = TARGET_PYBULLET_RTF.get(n) if backend == "pybullet" else None
        ref = REFERENCE_CTRLAVIARY_RTF.get(n) if backend == "pybullet" else None
        lines.append(f"{backend:<10} {n:>6} {r['steps_per_s']:>10.2f} {r['real_time_factor']:>12.1f} "
                     f"{'' if target is None else f'{target:.0f}':>9} {'' if ref is None else f'{ref:.1f}':>13}  "
                     f"{target_mark(r['real_time_factor'], target, 'higher')}".rstrip())
    return lines


def format_radio_line(obstacles: int, ms: float, target_ms: float = TARGET_RADIO_MS_1000) -> str:
    """One radio-update figure with its target, `MISSED` when it is not below it."""
    return with_target(f"  {obstacles:>2} obstacles, static positions: {ms:8.2f} ms   (target < {target_ms:.0f} ms)",
                       ms, target_ms, "lower")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m swarm_env.benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=integer(2, note="drones"), nargs="+", default=[8, 32, 128])
    parser.add_argument("--backends", nargs="+", default=["kinematic", "pybullet"], choices=["kinematic", "pybullet"])
    parser.add_argument("--periods", type=integer(1), default=10, help="env steps (control periods) per measurement")
    parser.add_argument("--radio-nodes", type=integer(1, note="nodes"), default=1000)
    parser.add_argument("--seed", type=integer(0, note="random seeds are non-negative"), default=0)
    args = parser.parse_args(argv)

    rows = []
    jobs = [(b, n) for b in args.backends for n in args.sizes]
    for backend, n in tqdm(jobs, desc="env benchmark", unit="case"):
        rows.append((backend, n, time_env(backend, n, args.periods, args.seed)))
    print("\nEnvironment (one step = one control period of 1 s; pybullet at 240 Hz physics)")
    print("\n".join(format_env_rows(rows)))

    print(f"\nRadio update at {args.radio_nodes} nodes (gains, SINR, GMSK goodput, capacity)")
    for obstacles in (0, 10):
        ms = 1e3 * time_radio(args.radio_nodes, obstacles)
        # the target is for 1 000 nodes; other sizes print the figure alone
        print(format_radio_line(obstacles, ms) if args.radio_nodes == 1000 else
              f"  {obstacles:>2} obstacles, static positions: {ms:8.2f} ms")


if __name__ == "__main__":
    main()
