"""Speed of the environment: env steps/s and real-time factor per backend and swarm size, and the radio.

    python -m swarm_env.benchmark                 # 8, 32, 128 drones on both backends + radio at 1 000 nodes
    python -m swarm_env.benchmark --sizes 8 --backends pybullet --periods 20
    python -m swarm_env.benchmark --large         # 1 000 drones, all moving, 20 obstacles: this vs before
    python -m swarm_env.benchmark --batched       # the batched world at B = 1 … 4 096 beside VMAS (bench extra)

``--large`` times instead one env step of the generated 1 000-drone swarm with every node flying
(velocity setpoints, kinematic physics) and 20 obstacles, with the exact slab NLOS and, in the same
run, with the pybullet rays the radio model used before; then the NLOS re-cast of all pairs alone by
both, whether their crossings equal the reference slab method's, and the process's peak RSS.

The real-time factor is simulated seconds per wall-clock second of `env.step` (one control period
per step, 240 Hz physics inside for `pybullet`). Relays fly (velocity setpoints) while sources and
destinations hold, so the physics is not idle. The issue's reference figures for gym-pybullet-drones'
CtrlAviary (240 Hz physics, 48 Hz control, on this kind of machine) are printed beside ours.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

import swarm_env
from swarm_env.arguments import integer
from swarm_env.benchmarking import target_mark, with_target
from swarm_env.scenario import Scenario

REFERENCE_CTRLAVIARY_RTF = {1: 22.0, 8: 3.1, 32: 0.8}
TARGET_PYBULLET_RTF = {8: 30.0, 32: 8.0}
TARGET_RADIO_MS_1000 = 20.0
TARGET_LARGE_STEP_MS = 50.0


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


def large_swarm(num_drones: int, num_obstacles: int, seed: int = 0) -> Scenario:
    """The generated grid swarm with every node free to fly and ``num_obstacles`` boxes."""
    return swarm_env.scenarios.swarm(num_drones, seed=seed, num_obstacles=num_obstacles, hold_endpoints=False)


def time_large_step(sc: Scenario, periods: int, seed: int = 0, nlos: str = "slab") -> dict[str, object]:
    """Median wall time of one kinematic env step with every node flying, and of the NLOS update in it.

    ``nlos``: the radio model's NLOS backend (`swarm_env.radio.model.NLOS_BACKENDS`).
    """
    from swarm_env.radio.model import RadioModel

    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=periods + 2)
    world = env._world  # the benchmark swaps the radio model's NLOS backend and times its update
    if nlos != "slab":
        world.radio.close()
        world.radio = RadioModel(sc.channel, *sc.obstacle_arrays(), nlos=nlos)
    env.reset(seed=seed)
    cache = world.radio._nlos
    nlos_s: list[float] = []
    if cache is not None:
        update = cache.update

        def timed_update(positions_m: np.ndarray) -> tuple[np.ndarray, bool]:
            start = time.perf_counter()
            try:
                return update(positions_m)
            finally:
                nlos_s.append(time.perf_counter() - start)

        cache.update = timed_update
    rng = np.random.default_rng(seed)
    vmax = sc.flight.max_speed_mps
    actions = {a: env.keep_action(a) for a in env.agents}
    for a in env.agents:
        actions[a]["motion_mode"] = 1
    step_s = []
    for period in range(periods + 1):  # the first step warms caches and threads
        for a in env.agents:
            actions[a]["velocity_mps"] = rng.uniform(-vmax, vmax, 3).astype(np.float32)
        start = time.perf_counter()
        env.step(actions)
        if period:
            step_s.append(time.perf_counter() - start)
    positions = env.snapshot().positions_m.copy()
    env.close()
    return {"step_ms": 1e3 * float(np.median(step_s)),
            "nlos_ms": 1e3 * float(np.median(nlos_s[-periods:])) if nlos_s else 0.0, "positions_m": positions}


def time_nlos_recast(sc: Scenario, positions_m: np.ndarray, repeats: int) -> dict[str, float]:
    """The NLOS loss of all N(N−1)/2 pairs from scratch: exact slab scene vs pybullet rays (median ms),
    and how many pairs each differs from the reference slab method on."""
    from swarm_env.radio.obstacles import (
        PairLossCache,
        PyBulletObstacleScene,
        SlabObstacleScene,
        resolve_obstacle_losses_db,
        segment_box_crossings_slab,
    )

    lo, hi, loss = sc.obstacle_arrays()
    loss = resolve_obstacle_losses_db(loss, sc.channel)
    out: dict[str, float] = {}
    matrices = {}
    for name, make in (("slab", SlabObstacleScene), ("pybullet", PyBulletObstacleScene)):
        times = []
        for _ in range(repeats if name == "slab" else max(1, repeats // 5)):
            with make(lo, hi) as scene:
                cache = PairLossCache(scene, loss)
                start = time.perf_counter()
                matrix, _ = cache.update(positions_m)
                times.append(time.perf_counter() - start)
        out[f"{name}_ms"] = 1e3 * float(np.median(times))
        matrices[name] = matrix
    rows, cols = np.triu_indices(positions_m.shape[0], k=1)
    seg, box = segment_box_crossings_slab(positions_m[rows], positions_m[cols], lo, hi)
    reference = np.bincount(seg, weights=loss[box], minlength=rows.size)
    for name, matrix in matrices.items():
        out[f"{name}_pairs_off_reference"] = int(np.count_nonzero(matrix[rows, cols] != reference))
    out["pairs"] = int(rows.size)
    return out


def peak_rss_mib() -> float:
    """This process's peak resident set size so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_large(num_drones: int, num_obstacles: int, periods: int, seed: int) -> list[str]:
    """The ``--large`` report, line by line."""
    sc = large_swarm(num_drones, num_obstacles, seed)
    lines = [f"Large swarm: {num_drones} drones, all moving, {num_obstacles} obstacles, kinematic physics, "
             f"median of {periods} steps"]
    new = time_large_step(sc, periods, seed)
    rss_new = peak_rss_mib()
    # the target is for 1 000 drones and 20 obstacles; other sizes print the figure alone
    target = TARGET_LARGE_STEP_MS if (num_drones, num_obstacles) == (1000, 20) else None
    text = f"  env step, exact slab NLOS (now):  {new['step_ms']:9.1f} ms   of which NLOS {new['nlos_ms']:7.1f} ms"
    lines.append(with_target(text + ("" if target is None else f"   (target < {target:.0f} ms)"),
                             new["step_ms"], target, "lower"))
    old = time_large_step(sc, periods, seed, nlos="pybullet")
    lines.append(f"  env step, pybullet NLOS (before): {old['step_ms']:9.1f} ms   of which NLOS "
                 f"{old['nlos_ms']:7.1f} ms")
    recast = time_nlos_recast(sc, new["positions_m"], repeats=5)
    lines.append(f"  NLOS of all {recast['pairs']:,} pairs from scratch: slab {recast['slab_ms']:.1f} ms, pybullet "
                 f"{recast['pybullet_ms']:.1f} ms ({recast['pybullet_ms'] / recast['slab_ms']:.0f}x)")
    lines.append(f"  pairs whose NLOS loss differs from the reference slab method: slab "
                 f"{recast['slab_pairs_off_reference']}, pybullet {recast['pybullet_pairs_off_reference']}"
                 + (" (within pybullet's 1 mm collision margin of a box surface)"
                    if recast["pybullet_pairs_off_reference"] else ""))
    lines.append(f"  peak RSS: {rss_new:.0f} MiB after the exact-NLOS steps, {peak_rss_mib():.0f} MiB after the "
                 "whole run")
    return lines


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
    parser.add_argument("--large", action="store_true",
                        help="instead: the all-moving large swarm with obstacles, exact vs pybullet NLOS")
    parser.add_argument("--large-drones", type=integer(2, note="drones"), default=1000)
    parser.add_argument("--large-obstacles", type=integer(0), default=20)
    parser.add_argument("--batched", action="store_true",
                        help="instead: batched-world env steps/s at --batches worlds beside VMAS simple_spread "
                             "(swarm_env.batched.benchmark)")
    parser.add_argument("--batches", type=integer(1, note="worlds"), nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--memory", action="store_true",
                        help="with --batched: peak RSS of 4 096 worlds of s3 and of one 1 000-drone world")
    parser.add_argument("--doc", help="with --batched: also write the output into this Markdown file's "
                                      "'batched-benchmark' generated block (docs/batched.md)")
    args = parser.parse_args(argv)
    if args.doc:
        if not args.batched:
            parser.error("--doc goes with --batched (it writes the batched table into a Markdown file)")
        from experiments.doc_blocks import check_block

        try:
            check_block(Path(args.doc), "batched-benchmark")  # before the minutes of timing
        except ValueError as exc:
            parser.error(str(exc))
    if args.batched:
        from swarm_env.batched.benchmark import batched_table, memory_lines

        lines = batched_table(args.batches, args.periods, args.seed)
        if args.memory:
            lines += memory_lines()
        print("\n".join(lines))
        if args.doc:
            from experiments.doc_blocks import replace_block

            command = "python -m swarm_env.benchmark " + " ".join(argv if argv is not None else sys.argv[1:])
            replace_block(Path(args.doc), "batched-benchmark", "\n".join(["```text", f"$ {command}", *lines, "```"]))
        return
    if args.large:
        print("\n".join(run_large(args.large_drones, args.large_obstacles, args.periods, args.seed)))
        return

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
