"""How long one radio update takes: ``python -m swarm_env.radio.benchmark [num_nodes ...]``.

A radio update is one :meth:`RadioModel.evaluate` — gains, interference, SINR, GMSK goodput and
capacity for all N² pairs — on nodes placed uniformly in a 100 m cube, every node transmitting
with a fresh random power in [−20, +10] dBm each call. Two motion cases:

* static (hold mode): positions never change, so gains and obstacle crossings come from the caches
  after the first (untimed) call and only the power-dependent work is timed;
* moving: every node moves by up to 1 m per axis before each call (v_max·Δt of MATH.md §1), so every
  gain is recomputed and, with obstacles, every pair is re-cast.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarm_env.arguments import integer
from swarm_env.radio.model import RadioModel
from swarm_env.radio.params import ChannelParams

BOX_SIDE_M = 100.0


def random_boxes(num_obstacles: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Boxes 2–10 m on a side with centres uniform in the cube (walls, sheds, tree clumps)."""
    centres = rng.uniform(0.0, BOX_SIDE_M, (num_obstacles, 3))
    half = rng.uniform(1.0, 5.0, (num_obstacles, 3))
    return centres - half, centres + half


def time_radio_update(
    num_nodes: int,
    repeats: int = 20,
    num_obstacles: int = 0,
    seed: int = 0,
    *,
    moving: bool = False,
    params: ChannelParams | None = None,
    num_threads: int | None = None,
) -> float:
    """Median wall-clock seconds of one ``evaluate`` call (see the module docstring)."""
    if num_nodes < 1 or repeats < 1 or num_obstacles < 0:
        raise ValueError("need num_nodes >= 1, repeats >= 1 and num_obstacles >= 0")
    params = params if params is not None else ChannelParams()
    rng = np.random.default_rng(seed)
    box_min, box_max = random_boxes(num_obstacles, rng)
    positions = rng.uniform(0.0, BOX_SIDE_M, (num_nodes, 3))
    transmitting = np.ones(num_nodes, dtype=bool)
    channel = rng.integers(0, params.num_channels, num_nodes)

    def powers_w() -> np.ndarray:
        return 10.0 ** ((rng.uniform(-20.0, 10.0, num_nodes) - 30.0) / 10.0)

    with RadioModel(params, box_min, box_max, np.full(num_obstacles, np.nan), num_threads=num_threads) as model:
        model.reset(num_nodes, rng)
        model.evaluate(positions, powers_w(), transmitting, channel)  # warm caches and threads
        times_s = []
        for _ in range(repeats):
            if moving:
                positions = np.clip(positions + rng.uniform(-1.0, 1.0, positions.shape), 0.0, BOX_SIDE_M)
            power = powers_w()
            start = time.perf_counter()
            model.evaluate(positions, power, transmitting, channel)
            times_s.append(time.perf_counter() - start)
    return float(np.median(times_s))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m swarm_env.radio.benchmark",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("num_nodes", type=integer(1, note="nodes"), nargs="*", default=[100, 1000],
                        help="swarm sizes to time (default 100 1000)")
    parser.add_argument("--obstacles", type=integer(0), default=20, help="boxes in the obstacle cases")
    parser.add_argument("--repeats", type=integer(1), default=20, help="timed calls per case (median)")
    parser.add_argument("--moving-obstacle-repeats", type=integer(1), default=3, help="that case is slow")
    args = parser.parse_args(argv)
    print(f"{'nodes':>6} {'obstacles':>9} {'motion':>7} {'median ms':>10}")
    for n in args.num_nodes:
        for boxes in dict.fromkeys((0, args.obstacles)):  # once when --obstacles 0
            for moving in (False, True):
                reps = args.moving_obstacle_repeats if (moving and boxes) else args.repeats
                t = time_radio_update(n, repeats=reps, num_obstacles=boxes, moving=moving)
                print(f"{n:>6} {boxes:>9} {'moving' if moving else 'static':>7} {1e3 * t:>10.2f}")


if __name__ == "__main__":
    main()
