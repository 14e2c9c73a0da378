"""Is a scheme's end state stable to where the free relays start? (issue 17: ≤ 5 % for 2 cm)

    python -m experiments.stability --scenarios s5_fdm s6_fdm --draws 10

runs the scheme (default SwarmControl) once from the scenario's configured start and once per draw
with every free relay's configured start moved ``--offset-m`` (default 2 cm) in a random direction
(draw k: `numpy.random.default_rng([seed, k])`), same env seed (same start jitter, noise and
fading draws), and prints each draw's end network throughput (mean of the last ``--window``
periods) and its relative change from the unmoved run; the verdict holds when the largest change is
at most ``--tolerance`` (default 5 %). ``--out DIR`` writes ``stability.json`` atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

DEFAULT_SCENARIOS = ("s5_fdm", "s6_fdm")


def moved_scenario(scenario: Any, offset_m: float, draw: int, seed: int) -> Any:
    """``scenario`` with every free relay's start moved ``offset_m`` in a random direction (draw 0: none)."""
    if draw == 0:
        return scenario
    rng = np.random.default_rng([seed, draw])
    nodes = []
    for node in scenario.nodes:
        if node.movable:
            direction = rng.normal(size=3)
            step = offset_m * direction / np.linalg.norm(direction)
            node = dataclasses.replace(node, position_m=tuple(float(x) for x in np.add(node.position_m, step)))
        nodes.append(node)
    return scenario.with_changes(nodes=tuple(nodes))


def run_one(job: tuple[str, str, int, int, int, int, float]) -> dict[str, Any]:
    """(scenario, scheme, seed, draw, periods, window, offset) -> the draw's end throughput."""
    import controllers
    from experiments.episode import make_env, policy_options, settled_message_size
    from experiments.spec import RunSpec, resolve_scenario

    name, scheme, seed, draw, periods, window, offset = job
    spec = RunSpec(study="stability", scenario=name, controller=scheme, seed=seed, periods=periods, window=window)
    scenario = moved_scenario(resolve_scenario(name), offset, draw, seed)
    env = make_env(spec, scenario, settled_message_size(spec, scenario))
    try:
        trace = controllers.run_episode(env, controllers.make_policies(scheme, env, **policy_options(spec, env)),
                                        seed=seed)
    finally:
        env.close()
    end = trace.throughput_bps()[-window:].mean(axis=0)
    return {"scenario": name, "draw": draw, "throughput_bps": float(np.sum(end)),
            "session_bps": [float(x) for x in end]}


def summarize(records: Sequence[dict[str, Any]], tolerance: float) -> dict[str, dict[str, Any]]:
    """Per scenario: the unmoved throughput, each draw's relative change, the largest, the verdict."""
    out: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(r["scenario"] for r in records):
        rows = sorted((r for r in records if r["scenario"] == name), key=lambda r: r["draw"])
        base = rows[0]["throughput_bps"]
        changes = [abs(r["throughput_bps"] - base) / base if base > 0 else float("inf") for r in rows[1:]]
        worst = max(changes, default=0.0)
        out[name] = {"unmoved_bps": base, "changes": changes, "max_change": worst, "holds": worst <= tolerance}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from experiments.spec import UsageError, check_choice, check_scenarios, controller_names, resolve_scenario
    from swarm_env.files import atomic_write_text

    parser = argparse.ArgumentParser(prog="python -m experiments.stability", description=__doc__.split("\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--scheme", default="swarmcontrol")
    parser.add_argument("--draws", type=int, default=10)
    parser.add_argument("--offset-m", type=float, default=0.02)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--periods", type=int, default=60)
    parser.add_argument("--window", type=int, default=20)
    parser.add_argument("--tolerance", type=float, default=0.05)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    problem = None
    if args.draws < 1 or args.periods < 1 or not 1 <= args.window <= args.periods:
        problem = (f"--draws/--periods/--window: got {args.draws}/{args.periods}/{args.window}; allowed: draws and "
                   "periods >= 1, 1 <= window <= periods")
    elif args.offset_m <= 0 or args.tolerance <= 0:
        problem = f"--offset-m/--tolerance: got {args.offset_m}/{args.tolerance}; allowed: > 0"
    else:
        try:
            check_choice("--scheme", [args.scheme], controller_names())
            check_scenarios(args.scenarios)
        except UsageError as exc:
            problem = str(exc)
        else:
            fixed = [n for n in args.scenarios if not any(nd.movable for nd in resolve_scenario(n).nodes)]
            if fixed:
                problem = f"--scenarios: got {fixed} with no free relay; allowed: scenarios where some node may fly"
    if problem:
        print(problem, file=sys.stderr)
        return 2
    jobs = [(name, args.scheme, args.seed, draw, args.periods, args.window, args.offset_m)
            for name in args.scenarios for draw in range(args.draws + 1)]
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        records = list(tqdm(pool.map(run_one, jobs), total=len(jobs), desc="runs", disable=args.no_progress))
    summary = summarize(records, args.tolerance)
    print(f"| scenario | unmoved kbit/s | largest change over {args.draws} draws of {100 * args.offset_m:g} cm | "
          f"≤ {100 * args.tolerance:g} % |")
    print("|---|---|---|---|")
    for name, row in summary.items():
        print(f"| {name} | {row['unmoved_bps'] / 1e3:.1f} | {100 * row['max_change']:.2f} % | "
              f"{'holds' if row['holds'] else 'fails'} |")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out / "stability.json",
                          json.dumps({"argv": list(sys.argv), "records": records, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
