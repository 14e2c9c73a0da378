"""Throughput of the flight backends: physics steps per wall second and real-time factor.

The scenario is a grid of drones 3 m apart at 2 m altitude: every fourth node in hold mode, the
others re-commanded every 0.5 s control period (the environment's step), alternating between
position targets within 1 m of home and random velocity setpoints, so the safety layer, the
position loop and the velocity loop are all exercised. Only ``advance`` is timed; ``reset`` (body
creation) is reported separately.

Run ``python -m swarm_env.flight.benchmark`` for the table of 8, 32 and 128 drones.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from swarm_env.arguments import integer, number
from swarm_env.flight import FLIGHT_BACKENDS, FlightConfig, FlightSetpoints, make_flight_backend
from swarm_env.flight.base import MODE_POSITION, MODE_VELOCITY

CONTROL_PERIOD_S = 0.5
GRID_SPACING_M = 3.0


def benchmark_scenario(num_drones: int) -> tuple[FlightConfig, np.ndarray]:
    """The grid swarm used by :func:`time_flight`: (config, initial positions)."""
    side = math.ceil(math.sqrt(num_drones))
    idx = np.arange(num_drones)
    home = np.stack(((idx % side) * GRID_SPACING_M, (idx // side) * GRID_SPACING_M, np.full(num_drones, 2.0)), axis=1)
    margin = 3.0
    config = FlightConfig(
        bounds_min_m=np.array([-margin, -margin, 0.0]),
        bounds_max_m=np.array([(side - 1) * GRID_SPACING_M + margin] * 2 + [6.0]),
        hold=idx % 4 == 0,
        static=np.zeros(num_drones, dtype=bool),
    )
    return config, home


def _setpoints(home: np.ndarray, rng: np.random.Generator, period: int) -> FlightSetpoints:
    n = home.shape[0]
    mode = np.where((np.arange(n) + period) % 2 == 0, MODE_POSITION, MODE_VELOCITY).astype(np.int8)
    value = np.where(
        (mode == MODE_POSITION)[:, None],
        home + rng.uniform(-1.0, 1.0, size=(n, 3)),
        rng.uniform(-0.7, 0.7, size=(n, 3)),
    )
    return FlightSetpoints(mode, value)


def time_flight(backend: str, num_drones: int, sim_seconds: float = 5.0, seed: int = 0) -> dict[str, Any]:
    """Simulate ``sim_seconds`` of the benchmark swarm and report throughput.

    Returns backend, num_drones, sim_seconds, physics_hz, physics_steps, wall_s, cpu_s, reset_s,
    steps_per_s (physics steps of the whole swarm per wall second), drone_steps_per_s,
    real_time_factor (simulated seconds per wall second) and cpu_real_time_factor (per CPU second
    of this process, which a machine shared with other jobs disturbs less).
    """
    config, home = benchmark_scenario(num_drones)
    rng = np.random.default_rng(seed)
    flight = make_flight_backend(backend, config)
    try:
        t0 = time.perf_counter()
        flight.reset(home, rng)
        reset_s = time.perf_counter() - t0
        periods = max(1, round(sim_seconds / CONTROL_PERIOD_S))
        plans = [_setpoints(home, rng, k) for k in range(periods)]
        t0 = time.perf_counter()
        c0 = time.process_time()
        for setpoints in plans:
            flight.apply(setpoints)
            state = flight.advance(CONTROL_PERIOD_S)
        wall_s = time.perf_counter() - t0
        cpu_s = time.process_time() - c0
    finally:
        flight.close()
    steps = round(state.time_s * config.physics_hz)
    return {
        "backend": backend,
        "num_drones": num_drones,
        "sim_seconds": state.time_s,
        "physics_hz": config.physics_hz,
        "physics_steps": steps,
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "reset_s": reset_s,
        "steps_per_s": steps / wall_s,
        "drone_steps_per_s": steps * num_drones / wall_s,
        "real_time_factor": state.time_s / wall_s,
        # simulated seconds per CPU second of this process: less sensitive to a busy machine
        "cpu_real_time_factor": state.time_s / max(cpu_s, 1e-9),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m swarm_env.flight.benchmark",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=list(FLIGHT_BACKENDS), choices=FLIGHT_BACKENDS)
    parser.add_argument("--drones", nargs="+", type=integer(1, note="drones"), default=[8, 32, 128])
    parser.add_argument("--sim-seconds", type=number(above=0, unit="simulated s"), default=5.0)
    parser.add_argument("--seed", type=integer(0, note="random seeds are non-negative"), default=0)
    parser.add_argument("--repeats", type=integer(1), default=3, help="runs per case (the best is shown)")
    args = parser.parse_args(argv)
    print(
        f"{'backend':>10} {'drones':>6} {'steps/s':>10} {'drone-steps/s':>14} {'RTF':>8} {'RTF(cpu)':>9} {'reset s':>8}"
    )
    for backend in args.backends:
        for n in args.drones:
            # best of a few repeats: the machine may be shared; the minimum is the code's cost
            runs = [time_flight(backend, n, args.sim_seconds, args.seed) for _ in range(args.repeats)]
            r = max(runs, key=lambda x: x["real_time_factor"])
            print(
                f"{backend:>10} {n:>6} {r['steps_per_s']:>10.0f} {r['drone_steps_per_s']:>14.0f} "
                f"{r['real_time_factor']:>7.1f}x {r['cpu_real_time_factor']:>8.1f}x {r['reset_s']:>8.3f}"
            )


if __name__ == "__main__":
    main()
