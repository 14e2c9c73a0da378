"""scale: throughput and timing as the swarm grows from 8 to 500 drones (kinematic backend).

Generated grid swarms (`swarm_env.scenarios.swarm(N)`: 10 m spacing, one session per 8 drones),
every scheme, short runs. Per size and scheme: the network throughput, the controller's compute
per control period (sum over all nodes, and per node) and the env's step time. Sizes run in
ascending waves; a scheme whose run at one size hit the ``--max-seconds`` budget is not run at the
larger sizes (the report says so), and each run stops after the step that exceeds the budget.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments import plots
from experiments.report import estimate, group_summaries, markdown_table
from experiments.spec import RunSpec, UsageError
from experiments.studies import options
from experiments.studies.common import Sweep, common_fields, protocol_lines, resolve

NAME = "scale"
TITLE = "Scaling: throughput and controller time versus swarm size"
DEFAULT_SIZES = options.SCALE_SIZES
DEFAULTS = options.DEFAULTS[NAME]
KBPS = 1e3


add_arguments = options.add_scale_arguments  # defined there so that --help imports nothing heavy


def build_specs(args: argparse.Namespace) -> tuple[Sweep, list[RunSpec]]:
    bad = [n for n in args.sizes if n < 8]
    if bad or not args.sizes:
        raise UsageError(f"--sizes: got {bad or args.sizes}; allowed: integers >= 8 (drones)")
    if not args.max_seconds > 0:  # NaN too
        raise UsageError(f"--max-seconds: got {args.max_seconds}; allowed: a number of seconds > 0")
    if args.scenarios:
        raise UsageError("--scenarios: not used by scale; allowed: --sizes N ... (generated swarm<N> scenarios)")
    args.scenarios = [f"swarm{n}" for n in sorted(set(args.sizes))]
    sweep = resolve(args, DEFAULTS)
    specs = [RunSpec(study=NAME, scenario=sc, controller=c, seed=seed, max_seconds=args.max_seconds,
                     **common_fields(sweep, c))
             for sc in sweep.scenarios for c in sweep.controllers for seed in sweep.seeds]
    return sweep, specs


def protocol(sweep: Sweep, args: argparse.Namespace) -> list[str]:
    return protocol_lines(sweep, [f"sizes: {', '.join(s.removeprefix('swarm') for s in sweep.scenarios)} drones; "
                                  f"budget {args.max_seconds:.0f} s per run",
                                  "controller time: wall time of every node's act() per period, run one after "
                                  "another in one process; per node = that / N"])


def size_of(scenario: str) -> int:
    return int(scenario.removeprefix("swarm"))


def waves(specs: list[RunSpec]) -> list[list[RunSpec]]:
    """One wave per size, smallest first."""
    sizes = sorted({size_of(s.scenario) for s in specs})
    return [[s for s in specs if size_of(s.scenario) == n] for n in sizes]


def prune(wave: list[RunSpec], finished: list[dict[str, Any]]) -> tuple[list[RunSpec], dict[str, str]]:
    """Drop the runs of schemes that hit the budget (or failed) at a smaller size."""
    stopped: dict[str, int] = {}
    for r in finished:
        s = r["summary"]
        if s["steps_run"] < s["periods"]:
            stopped[s["controller"]] = min(stopped.get(s["controller"], 10**9), s["num_nodes"])
    keep, skipped = [], {}
    for spec in wave:
        if spec.controller in stopped and size_of(spec.scenario) > stopped[spec.controller]:
            skipped[spec.key] = (f"{spec.controller} at {spec.scenario}: skipped, its run at "
                                 f"{stopped[spec.controller]} drones hit the {spec.max_seconds:.0f} s budget")
        else:
            keep.append(spec)
    return keep, skipped


def report(records: list[dict[str, Any]], sweep: Sweep, args: argparse.Namespace, out_dir: Path
           ) -> tuple[str, list[Path]]:
    groups = group_summaries(records, lambda s: (s["scenario"], s["controller"]))
    sizes = [size_of(s) for s in sweep.scenarios]
    rows = []
    for sc, n in zip(sweep.scenarios, sizes, strict=True):
        for c in sweep.controllers:
            g = groups.get((sc, c), [])
            if not g:
                rows.append([n, c, "not run", "", "", "", "", "", ""])
                continue
            steps = f"{min(s['steps_run'] for s in g)}/{g[0]['periods']}"
            rows.append([n, c, g[0]["num_sessions"], estimate(g, "throughput_bps").format(KBPS),
                         estimate(g, "act_s_per_step").format(1e-3, 1),
                         estimate(g, "act_s_per_node_step").format(1e-3, 3),
                         estimate(g, "env_step_s").format(1e-3, 1), estimate(g, "setup_s").format(1, 1), steps])
    parts = ["## Throughput and time per control period versus swarm size", "",
             markdown_table(["drones", "scheme", "sessions", "throughput (kbit/s)",
                             "controller time / period (ms, all nodes)",
                             "per node (ms)", "env step (ms)", "setup: env + policy reset (s)", "periods run"], rows),
             ""]
    skipped = getattr(args, "skipped_runs", {})
    if skipped:
        parts += ["Not run (budget):", "", *[f"- {reason}" for reason in skipped.values()], ""]
    def series(column: str, scale: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        out = {}
        for c in sweep.controllers:
            pts = [(n, estimate(groups[(sc, c)], column).mean / scale) for sc, n in zip(sweep.scenarios, sizes,
                                                                                     strict=True)
                   if groups.get((sc, c))]
            if pts:
                out[c] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
        return out

    files = [plots.scaling(
        out_dir / "scale.png", f"Scaling with swarm size ({sweep.periods} periods per run, last {sweep.window} "
        "averaged)",
        {"network throughput": series("throughput_bps", KBPS),
         "controller time per period (all nodes)": series("act_s_per_step", 1e-3),
         "env step time": series("env_step_s", 1e-3)},
        {"network throughput": "network throughput (kbit/s)",
         "controller time per period (all nodes)": "wall time per period (ms)",
         "env step time": "wall time per step (ms)"},
        log_y=("controller time per period (all nodes)", "env step time"))]
    largest = []
    for c in sweep.controllers:
        done = [n for sc, n in zip(sweep.scenarios, sizes, strict=True)
                if groups.get((sc, c)) and all(s["steps_run"] == s["periods"] for s in groups[(sc, c)])]
        largest.append(f"{c}: {max(done) if done else 'none'}")
    parts.append(f"Largest swarm each scheme ran in full: {'; '.join(largest)} (drones).")
    return "\n".join(parts), files
