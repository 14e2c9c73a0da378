"""switch: objective switching and session stop on Scenario 1 — the paper's Fig. 8.

Two runs per seed, one under each objective (default max_log_rate and min_power), with session 1
stopped half way (``--stop-s``; the paper stops it at 180 s, which ``--full`` uses). The paper's
finding: under max-log-rate the session-2 nodes then raise their power and TCP rate, under
min-power they raise neither. A third run switches the objective live (``--switch-s``): the env
scores the new objective and every SwarmControl node recompiles its program
(`SwarmControlPolicy.set_directive`); the wall time of re-programming all nodes is our
counterpart of the paper's "< 3 s" reconfiguration.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments import plots
from experiments.paper import PAPER_RECONFIGURATION_S, PAPER_SESSION_STOP_S, PAPER_SWITCH
from experiments.report import fmt, markdown_table
from experiments.spec import RunSpec, UsageError, check_objectives, resolve_scenario
from experiments.stats import mean_ci
from experiments.studies import options
from experiments.studies.common import (
    Sweep,
    common_fields,
    protocol_lines,
    resolve,
)
from experiments.studies.compare import check_objective_schemes

NAME = "switch"
TITLE = "Objective switching and session stop (paper Fig. 8)"
DEFAULTS = options.DEFAULTS[NAME]
KBPS = 1e3


add_arguments = options.add_switch_arguments  # defined there so that --help imports nothing heavy


def _times(args: argparse.Namespace, sweep: Sweep) -> tuple[float, float]:
    stop_s = args.stop_s if args.stop_s is not None else (PAPER_SESSION_STOP_S if args.full and sweep.periods >
                                                          PAPER_SESSION_STOP_S else sweep.periods / 2)
    switch_s = args.switch_s if args.switch_s is not None else sweep.periods / 2
    for option, value in (("--stop-s", stop_s), ("--switch-s", switch_s)):
        if not 0 < value < sweep.periods:
            raise UsageError(f"{option}: got {value}; allowed: a time in (0, {sweep.periods}) s (inside the run)")
    return float(stop_s), float(switch_s)


def build_specs(args: argparse.Namespace) -> tuple[Sweep, list[RunSpec]]:
    sweep = resolve(args, DEFAULTS)
    check_objectives("--objectives", args.objectives)
    check_objective_schemes(next((o for o in args.objectives if o != "max_log_rate"), "max_log_rate"),
                            sweep.controllers)
    stop_s, switch_s = _times(args, sweep)
    for sc in sweep.scenarios:
        count = len(resolve_scenario(sc).sessions)
        if not 0 <= args.stop_session < count:
            raise UsageError(f"--stop-session: got {args.stop_session}; allowed: a session index in [0, {count - 1}] "
                             f"({sc} has {count} sessions)")
    specs = []
    for sc in sweep.scenarios:
        for c in sweep.controllers:
            for seed in sweep.seeds:
                base = {"study": NAME, "scenario": sc, "controller": c, "seed": seed, "detail": True,
                        "min_sinr_db": args.min_sinr_db, **common_fields(sweep, c)}
                specs += [RunSpec(objective=o, stop_session=args.stop_session, stop_s=stop_s, **base)
                          for o in args.objectives]
                if not args.no_live_switch:
                    specs.append(RunSpec(objective=args.objectives[0], switch_objective=args.objectives[1],
                                         switch_s=switch_s, **base))
    return sweep, specs


def protocol(sweep: Sweep, args: argparse.Namespace) -> list[str]:
    stop_s, switch_s = _times(args, sweep)
    lines = [f"session {args.stop_session + 1} stops at {stop_s:.0f} s under each of {', '.join(args.objectives)} "
             f"(the paper: {PAPER_SESSION_STOP_S:.0f} s)",
             f"min_power keeps SINR ≥ {args.min_sinr_db} dB on active links"]
    if not args.no_live_switch:
        lines.append(f"live run: {args.objectives[0]} → {args.objectives[1]} at {switch_s:.0f} s, all nodes "
                     "re-programmed")
    return protocol_lines(sweep, lines)


def _route_nodes(detail: dict[str, Any], session: int) -> list[int]:
    paths = detail.get("final_paths") or []
    route = paths[session] if session < len(paths) else None
    return list(route[:-1]) if route else []  # transmitters of the session's final route


def _before_after(series: np.ndarray, at_step: int, window: int) -> tuple[float, float]:
    w = max(1, min(window, at_step, len(series) - at_step))
    return float(np.mean(series[at_step - w:at_step])), float(np.mean(series[-w:]))


def _pair(values: list[tuple[float, float]], scale: float = 1.0, digits: int = 1) -> str:
    """'before → after', each the mean over seeds."""
    before = mean_ci([b for b, _ in values]).mean
    after = mean_ci([a for _, a in values]).mean
    return f"{fmt(before, digits, scale)} → {fmt(after, digits, scale)}"


def _verdict(power: list[tuple[float, float]], rate: list[tuple[float, float]]) -> str:
    """Did the other session's route nodes raise their power (> 0.5 dB) and rate (> 5 %)?"""
    d_power = mean_ci([a - b for b, a in power]).mean
    before_rate = mean_ci([b for b, _ in rate]).mean
    d_rate = mean_ci([a - b for b, a in rate]).mean
    rate_pct = 100.0 * d_rate / before_rate if before_rate > 0 else float("nan")
    return (f"power {'up' if d_power > 0.5 else 'not up'} ({fmt(d_power, 1)} dB), "
            f"rate {'up' if rate_pct > 5.0 else 'not up'} ({fmt(rate_pct, 0)} %)")


def stop_rows(records: list[dict[str, Any]], args: argparse.Namespace, window: int) -> list[list[str]]:
    rows = []
    other = 1 - args.stop_session if args.stop_session in (0, 1) else 0
    groups: dict[tuple, list] = {}
    for r in records:
        s = r["summary"]
        if s["stop_s"] is not None:
            groups.setdefault((s["scenario"], s["controller"], s["objective"]), []).append(r)
    for (sc, c, objective), group in groups.items():
        cells = {k: [] for k in ("thr", "power", "rate", "total")}
        for r in group:
            d = r["detail"]
            step = round(r["summary"]["stop_s"])
            thr = np.array(d["session_throughput_bps"])[:, other]
            nodes = _route_nodes(d, other)
            power = np.array(d["tx_power_dbm"])[:, nodes].mean(axis=1) if nodes else np.full(len(thr), np.nan)
            rate = np.array(d["source_rate_bps"])[:, other]
            total = np.array([row["tx_power_total_w"] for row in r["steps"]])
            for key, series in (("thr", thr), ("power", power), ("rate", rate), ("total", total)):
                cells[key].append(_before_after(series, step, window))

        rows.append([sc, c, objective, _pair(cells["thr"], KBPS), _pair(cells["power"]), _pair(cells["rate"], KBPS),
                     _pair(cells["total"], 1e-3), _verdict(cells["power"], cells["rate"])])
    return rows


def live_rows(records: list[dict[str, Any]], window: int) -> list[list[str]]:
    rows = []
    for r in records:
        s = r["summary"]
        if s["switch_objective"] is None:
            continue
        step = round(s["switch_s"])
        thr = np.array([row["network_throughput_bps"] for row in r["steps"]])
        total = np.array([row["tx_power_total_w"] for row in r["steps"]])
        t_before, t_after = _before_after(thr, step, window)
        p_before, p_after = _before_after(total, step, window)
        reconfig = next((e["reconfig_wall_s"] for e in r.get("events", []) if e["kind"] == "objective_switch"),
                        float("nan"))
        nodes = next((e["reprogrammed_nodes"] for e in r.get("events", []) if e["kind"] == "objective_switch"), 0)
        rows.append([s["scenario"], s["controller"], s["seed"], f"{s['objective']} → {s['switch_objective']}",
                     f"{fmt(t_before, 1, KBPS)} → {fmt(t_after, 1, KBPS)}",
                     f"{fmt(p_before, 1, 1e-3)} → {fmt(p_after, 1, 1e-3)}",
                     f"{fmt(reconfig, 2)} ({nodes} nodes)", f"< {PAPER_RECONFIGURATION_S:.0f}"])
    return rows


def _panels(record: dict[str, Any], tag: str) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    d = record["detail"]
    t = np.array(d["time_s"])
    thr = np.array(d["session_throughput_bps"])
    power = np.array(d["tx_power_dbm"])
    rate = np.array(d["source_rate_bps"])
    network = np.array([row["network_throughput_bps"] for row in record["steps"]])
    return {
        f"{tag}: throughput (kbit/s)": {"network": (t, network / KBPS),
                                        **{sid: (t, thr[:, j] / KBPS) for j, sid in enumerate(d["session_ids"])}},
        f"{tag}: tx power (dBm)": {n: (t, power[:, i]) for i, n in enumerate(d["node_ids"])
                                   if d["roles"][i] != "destination"},
        f"{tag}: source rate (kbit/s)": {sid: (t, rate[:, j] / KBPS) for j, sid in enumerate(d["session_ids"])},
    }


def report(records: list[dict[str, Any]], sweep: Sweep, args: argparse.Namespace, out_dir: Path
           ) -> tuple[str, list[Path]]:
    stop_s, switch_s = _times(args, sweep)
    window = sweep.window
    other = 2 if args.stop_session == 0 else 1
    parts = [f"## Session {args.stop_session + 1} stops at {stop_s:.0f} s: session {other} before → after",
             "", f"Means over the {window} periods before the stop and the last {window} periods, over "
             f"{len(sweep.seeds)} seed(s). Route nodes: the transmitters of session {other}'s final route.", "",
             markdown_table(["scenario", "scheme", "objective", f"session {other} throughput (kbit/s)",
                             f"session {other} route power (dBm)", f"session {other} source rate (kbit/s)",
                             "total tx power (mW)", "after the stop"], stop_rows(records, args, window)), "",
             f"The paper (Fig. 8): {PAPER_SWITCH}.", ""]
    live = live_rows(records, window)
    if live:
        parts += [f"## Live objective switch at {switch_s:.0f} s", "",
                  markdown_table(["scenario", "scheme", "seed", "objective", "network throughput (kbit/s)",
                                  "total tx power (mW)", "re-programming wall time (s)", "paper (s)"], live), "",
                  "Re-programming time: `set_directive` on every node in turn in one process (compile the "
                  "directive, instantiate each node program); on drones the nodes do it in parallel.", ""]
    files = []
    first = {}
    for r in records:
        s = r["summary"]
        first.setdefault((s["scenario"], s["controller"], s["objective"], s["switch_objective"], s["stop_s"]), r)
    for sc in sweep.scenarios:
        for c in sweep.controllers:
            stops = [first[k] for k in first if k[:2] == (sc, c) and k[4] is not None]
            if stops:
                panels: dict[str, Any] = {}
                rows = [_panels(r, r["summary"]["objective"]) for r in stops]
                for metric in range(3):  # rows: throughput, power, rate; columns: objectives
                    for p in rows:
                        key = list(p)[metric]
                        panels[key] = p[key]
                files.append(plots.time_series_grid(
                    out_dir / f"switch_{sc}_{c}_session_stop.png",
                    f"{sc}, {c}: session {args.stop_session + 1} stops at {stop_s:.0f} s (seed {sweep.seeds[0]})",
                    panels, "time (s)", {k: k.split(": ", 1)[1] for k in panels}, vlines={"session stop": stop_s},
                    ncols=len(stops)))
            lives = [first[k] for k in first if k[:2] == (sc, c) and k[3] is not None]
            for r in lives:
                s = r["summary"]
                live_panels = _panels(r, "live")
                files.append(plots.time_series_grid(
                    out_dir / f"switch_{sc}_{c}_live.png",
                    f"{sc}, {c}: live switch {s['objective']} → {s['switch_objective']} at {switch_s:.0f} s",
                    live_panels, "time (s)", {k: k.split(": ", 1)[1] for k in live_panels},
                    vlines={"objective switch": switch_s}, ncols=3))
    return "\n".join(parts), files
