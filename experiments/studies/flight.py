"""flight: the chamber flights of Scenarios 5 and 6 — the paper's Figs. 10–12.

Four relays free to fly, sources and destinations in hold mode, every scheme, 2-minute runs
(120 periods; ``--full``: 10 flights per scheme and scenario as in the paper). The report has the
Fig. 12 comparison (throughput per scheme, SwarmControl's gain beside the paper's 87 % and
231 %), throughput over time, and the drones' trajectories (Fig. 11).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments import plots
from experiments.spec import RunSpec, check_objectives
from experiments.studies import compare, options
from experiments.studies.common import (
    Sweep,
    common_fields,
    protocol_lines,
    resolve,
)

NAME = "flight"
TITLE = "Chamber flights with trajectories (paper Figs. 10–12)"
DEFAULTS = options.DEFAULTS[NAME]


add_arguments = options.add_flight_arguments  # defined there so that --help imports nothing heavy


def build_specs(args: argparse.Namespace) -> tuple[Sweep, list[RunSpec]]:
    sweep = resolve(args, DEFAULTS)
    check_objectives("--objective", [args.objective])
    compare.check_objective_schemes(args.objective, sweep.controllers)
    specs = [RunSpec(study=NAME, scenario=sc, controller=c, seed=seed, objective=args.objective, detail=True,
                     min_sinr_db=args.min_sinr_db, **common_fields(sweep, c))
             for sc in sweep.scenarios for c in sweep.controllers for seed in sweep.seeds]
    return sweep, specs


def protocol(sweep: Sweep, args: argparse.Namespace) -> list[str]:
    return protocol_lines(sweep, [f"objective: {args.objective}; relays free to fly, sources and destinations "
                                  "in hold mode; trajectories of the first seed"])


def report(records: list[dict[str, Any]], sweep: Sweep, args: argparse.Namespace, out_dir: Path
           ) -> tuple[str, list[Path]]:
    body, files = compare.report(records, sweep, args, out_dir, prefix=NAME)
    first: dict[tuple, dict] = {}
    for r in records:
        s = r["summary"]
        if s["seed"] == sweep.seeds[0]:
            first.setdefault((s["scenario"], s["controller"]), r)
    for sc in sweep.scenarios:
        runs = {f"{sc}, {c}": first[(sc, c)] for c in sweep.controllers if (sc, c) in first}
        if runs:
            files.append(plots.trajectories(
                out_dir / f"flight_{sc}_trajectories.png",
                f"{sc}: drone trajectories and throughput over {sweep.periods} s (seed {sweep.seeds[0]})",
                {k: r["detail"] for k, r in runs.items()},
                {k: (np.array([row["time_s"] for row in r["steps"]]),
                     np.array([row["network_throughput_bps"] for row in r["steps"]])) for k, r in runs.items()}))
    return body, files
