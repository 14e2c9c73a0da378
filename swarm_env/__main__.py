"""Run one episode of a scenario with the environment's default behaviour and print what happened.

    python -m swarm_env --scenario s1 --physics kinematic --periods 60
    python -m swarm_env --scenario s1 --periods 30 --animate s1.gif
    python -m swarm_env --list

Every node keeps its initial settings (min-hop routes, mid-range power, hover) and the sources'
rates follow AIMD, so this shows the uncontrolled network a controller starts from.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

import swarm_env
from swarm_env.environment.animation import check_animation_path, save_animation
from swarm_env.environment.config import OBJECTIVES, PHYSICS
from swarm_env.errors import SwarmEnvError
from swarm_env.files import atomic_path

RENDER_FORMATS = (".png", ".jpg", ".jpeg")
SCENARIO_FILES = (".yaml", ".yml", ".json")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m swarm_env", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s1", help="a registered name or a YAML/JSON file")
    parser.add_argument("--physics", default="kinematic", choices=PHYSICS)
    parser.add_argument("--objective", default="max_log_rate", choices=OBJECTIVES)
    parser.add_argument("--periods", type=int, default=60, help="control periods to run (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    parser.add_argument("--render", type=Path, help="write a PNG (or .jpg) of the final state here")
    parser.add_argument("--animate", type=Path,
                        help="write an animation of the episode here: .gif, or .mp4 where ffmpeg is installed")
    parser.add_argument("--fps", type=float, default=4.0, help="animation frames (control periods) per second")
    parser.add_argument("--list", action="store_true", help="list the registered scenarios and exit")
    return parser


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every value checked before the episode starts: one line naming the option and what it allows."""
    if args.periods < 1:
        parser.error(f"--periods: got {args.periods}; allowed: an integer >= 1")
    if args.seed < 0:
        parser.error(f"--seed: got {args.seed}; allowed: an integer >= 0 (random seeds are non-negative)")
    if not math.isfinite(args.fps) or args.fps <= 0:
        parser.error(f"--fps: got {args.fps}; allowed: a number of frames per second > 0")
    if args.render is not None and args.render.suffix.lower() not in RENDER_FORMATS:
        parser.error(f"--render: got {str(args.render)!r}; allowed: a file ending in {', '.join(RENDER_FORMATS)}")
    if args.animate is not None:
        try:
            check_animation_path(args.animate, "--animate")
        except SwarmEnvError as exc:
            parser.error(str(exc))


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list:
        for name in swarm_env.scenarios.names():
            print(f"{name:<10} {swarm_env.scenarios.describe(name).splitlines()[0]}")
        return 0
    _check(parser, args)
    scenario = args.scenario
    if Path(scenario).suffix.lower() in SCENARIO_FILES:
        try:
            scenario = swarm_env.Scenario.load(scenario)
        except SwarmEnvError as exc:
            parser.error(f"--scenario: {exc}")
    elif scenario not in swarm_env.scenarios.names():
        parser.error(f"--scenario: got {scenario!r}; allowed: {', '.join(swarm_env.scenarios.names())} or a "
                     f"scenario file ({', '.join(SCENARIO_FILES)})")
    try:
        env = swarm_env.parallel_env(scenario, physics=args.physics, objective=args.objective,
                                     max_periods=args.periods,
                                     render_mode="rgb_array" if args.render or args.animate else None)
    except SwarmEnvError as exc:
        parser.error(str(exc))
    env.reset(seed=args.seed)
    frames = [env.render()] if args.animate else []
    throughput = []
    for _ in tqdm(range(args.periods), desc=f"{env.scenario.name}/{args.physics}", unit="period"):
        env.step({a: env.keep_action(a) for a in env.agents})
        throughput.append(env.snapshot().session_throughput_bps)
        if args.animate:
            frames.append(env.render())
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
        _save_image(env.render(), args.render)
        print(f"  wrote {args.render}")
    if args.animate:
        count = save_animation(frames, args.animate, fps=args.fps)
        print(f"  wrote {args.animate} ({count} frames, {args.fps:g} per second)")
    env.close()
    return 0


def _save_image(image: np.ndarray, path: Path) -> None:
    """The final-state picture, written atomically with the user's umask."""
    import matplotlib.image

    with atomic_path(path, suffix=path.suffix) as tmp:
        matplotlib.image.imsave(tmp, image, format=path.suffix.lower().lstrip("."))


if __name__ == "__main__":
    raise SystemExit(main())
