"""relay: the mixed ground/aerial relay network of Scenario 4 under two objectives — the paper's Fig. 9.

Two ground nodes that cannot hear each other, six UAV relays between them. Per objective (default
max_log_rate and min_power): the recovered network throughput, and per node the transmit power
and the forwarding rate. The paper: node E uses > 20 dB more power and relays > 20 % more under
max-log-rate, and the network throughput is up to +100 % versus min-power (10 × 4-min runs, which
``--full`` uses).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments import plots
from experiments.paper import PAPER_RELAY
from experiments.report import estimate, fmt, group_summaries, markdown_table, mean_steps, pct
from experiments.spec import RunSpec, check_objectives
from experiments.stats import gain_percent, mean_ci
from experiments.studies import options
from experiments.studies.common import (
    Sweep,
    common_fields,
    protocol_lines,
    resolve,
)
from experiments.studies.compare import check_objective_schemes

NAME = "relay"
TITLE = "Mixed ground/aerial relay network (paper Fig. 9)"
DEFAULTS = options.DEFAULTS[NAME]
KBPS = 1e3


add_arguments = options.add_relay_arguments  # defined there so that --help imports nothing heavy


def build_specs(args: argparse.Namespace) -> tuple[Sweep, list[RunSpec]]:
    sweep = resolve(args, DEFAULTS)
    check_objectives("--objectives", args.objectives)
    for objective in args.objectives:
        check_objective_schemes(objective, sweep.controllers)
    specs = [RunSpec(study=NAME, scenario=sc, controller=c, seed=seed, objective=o, detail=True,
                     min_sinr_db=args.min_sinr_db, **common_fields(sweep, c))
             for sc in sweep.scenarios for c in sweep.controllers for o in args.objectives for seed in sweep.seeds]
    return sweep, specs


def protocol(sweep: Sweep, args: argparse.Namespace) -> list[str]:
    return protocol_lines(sweep, [f"objectives: {', '.join(args.objectives)} (min_power: SINR ≥ "
                                  f"{args.min_sinr_db} dB); per-node values are means over the final window "
                                  "and the seeds"])


def node_means(records: list[dict[str, Any]], key: str, window: int) -> np.ndarray:
    """Per node, the mean of a detail series over the final window, averaged over the runs."""
    rows = [np.asarray(r["detail"][key], dtype=float)[-window:].mean(axis=0) for r in records]
    return np.mean(rows, axis=0) if rows else np.zeros(0)


def report(records: list[dict[str, Any]], sweep: Sweep, args: argparse.Namespace, out_dir: Path
           ) -> tuple[str, list[Path]]:
    groups = group_summaries(records, lambda s: (s["scenario"], s["controller"], s["objective"]))
    parts, files = [], []
    for sc in sweep.scenarios:
        for c in sweep.controllers:
            runs = {o: [r for r in records if (r["summary"]["scenario"], r["summary"]["controller"],
                                               r["summary"]["objective"]) == (sc, c, o)] for o in args.objectives}
            runs = {o: rs for o, rs in runs.items() if rs}
            if not runs:
                continue
            ref = args.objectives[0]
            ref_mean = estimate(groups.get((sc, c, ref), []), "throughput_bps").mean
            rows = []
            for o in runs:
                e = estimate(groups[(sc, c, o)], "throughput_bps")
                gain = gain_percent(ref_mean, e.mean) if o != ref else float("nan")
                rows.append([o, e.format(KBPS), estimate(groups[(sc, c, o)], "tx_power_total_w").format(1e-3),
                             pct(gain) if o != ref else "—"])
            parts += [f"## {sc}, {c}: network throughput per objective ({len(sweep.seeds)} seeds)", "",
                      markdown_table(["objective", "throughput (kbit/s)", "total tx power (mW)",
                                      f"{ref} gain over it"], rows), "",
                      f"The paper: up to +{PAPER_RELAY['throughput_gain_percent']:.0f} % for max-log-rate over "
                      "min-power (10 × 4-min runs).", ""]
            any_run = next(iter(runs.values()))[0]
            nodes = any_run["detail"]["node_ids"]
            power = {o: node_means(rs, "tx_power_dbm", sweep.window) for o, rs in runs.items()}
            fwd = {o: node_means(rs, "forwarded_bps", sweep.window) for o, rs in runs.items()}
            node_rows = [[n, *(fmt(power[o][i], 1) for o in runs), *(fmt(fwd[o][i], 1, KBPS) for o in runs)]
                         for i, n in enumerate(nodes)]
            parts += [f"### {sc}, {c}: per node (mean of the last {sweep.window} periods)", "",
                      markdown_table(["node", *(f"power {o} (dBm)" for o in runs),
                                      *(f"forwarded {o} (kbit/s)" for o in runs)], node_rows), ""]
            idle = [n for i, n in enumerate(nodes) if all(fwd[o][i] <= 0 for o in runs)]
            if idle:
                parts += [f"{', '.join(idle)} forward nothing under any objective (off every route); their power "
                          "is the setting they keep, not radiated power.", ""]
            target = PAPER_RELAY["node"]
            others = [o for o in runs if o != ref]
            if target in nodes and ref in runs and others:
                i = nodes.index(target)
                alt = others[0]
                gap = power[ref][i] - power[alt][i]
                per_seed = mean_ci([float(np.mean(np.asarray(r["detail"]["forwarded_bps"])[-sweep.window:, i]))
                                    for r in runs[ref]]).mean
                alt_fwd = mean_ci([float(np.mean(np.asarray(r["detail"]["forwarded_bps"])[-sweep.window:, i]))
                                   for r in runs[alt]]).mean
                parts += [markdown_table(
                    ["node " + target, "ours", "paper"],
                    [[f"power {ref} − {alt} (dB)", fmt(gap, 1), f"> {PAPER_RELAY['power_gap_db']:.0f}"],
                     [f"forwarding gain {ref} over {alt}", pct(gain_percent(per_seed, alt_fwd)),
                      f"> {PAPER_RELAY['forwarding_gain_percent']:.0f} %"]]), ""]
            relay_idx = [i for i, r in enumerate(any_run["detail"]["roles"]) if r == "relay"] or list(range(len(nodes)))
            files.append(plots.node_bars(
                out_dir / f"relay_{sc}_{c}_nodes.png",
                f"{sc}, {c}: per-relay forwarding rate and power (mean of last {sweep.window} s, "
                f"{len(sweep.seeds)} seeds)", [nodes[i] for i in relay_idx],
                {"forwarding rate": {o: fwd[o][relay_idx] / KBPS for o in runs},
                 "transmit power": {o: power[o][relay_idx] for o in runs}},
                {"forwarding rate": "forwarded (kbit/s)", "transmit power": "tx power (dBm)"}))
            files.append(plots.time_series_grid(
                out_dir / f"relay_{sc}_{c}_throughput_time.png",
                f"{sc}, {c}: network throughput over time (mean of {len(sweep.seeds)} seeds)",
                {f"{sc}, {c}": {o: mean_steps(rs, "network_throughput_bps") for o, rs in runs.items()}},
                "time (s)", "network throughput (kbit/s)", KBPS))
    return "\n".join(parts), files
