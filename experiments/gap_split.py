"""Where a scheme's gap to the true-world reference comes from, layer by layer (issue 17).

    python -m experiments.gap_split --scenarios s3_fdm s5_fdm --seeds 10

runs the scheme (default SwarmControl) on each FDM scenario and seed, takes its end state (routes,
bands, powers, positions of the last period), and splits U_ref − U_run with
`decomposition.reference.gap_split`: how much Σ ln(r/1 kbit/s) the exact best rates for its own
configuration would add (the rate control loop), then searched powers, then searched bands, then the
reference's routes (and relay positions). Prints one row per seed and the mean per scenario with a
95 % t interval; ``--out DIR`` writes ``gap_split.json`` (atomically) and caches the references there
(``references.json``, the compare report's cache format, so a compare folder can be reused).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_SCENARIOS = ("toy_fdm", "s1_fdm", "s2_fdm", "s3_fdm", "s4_fdm", "s5_fdm", "s6_fdm")
PARTS = ("rates", "powers", "bands", "routes")


def end_state_of(snapshot: Any, scenario: Any) -> Any:
    """The scheme's `EndState` from the last period's snapshot (positions where some node may fly)."""
    from decomposition.reference.gap_split import EndState
    from swarm_env.units import w_to_dbm

    flies = any(node.movable for node in scenario.nodes)
    power = [float(w_to_dbm(max(float(w), 1e-15))) for w in snapshot.tx_power_w]
    return EndState(paths=tuple(None if p is None else tuple(int(i) for i in p) for p in snapshot.paths),
                    sub_band=tuple(int(b) for b in snapshot.channel), tx_power_dbm=tuple(power),
                    positions_m=tuple(tuple(float(x) for x in row) for row in snapshot.positions_m) if flies else None)


def run_one(job: tuple[str, str, int, int, int, str]) -> dict[str, Any]:
    """One run of ``scheme`` and its end state: (scenario, scheme, seed, periods, window, options JSON) -> record."""
    import controllers
    from decomposition.reference.gap_split import floored_log_utility
    from experiments.episode import build_scenario, make_env, policy_options, settled_message_size
    from experiments.spec import RunSpec

    name, scheme, seed, periods, window, options = job
    spec = RunSpec(study="gap_split", scenario=name, controller=scheme, seed=seed, periods=periods, window=window,
                   extra=tuple(sorted(json.loads(options).items())))
    scenario = build_scenario(spec)
    size = settled_message_size(spec, scenario)
    env = make_env(spec, scenario, size)
    try:
        trace = controllers.run_episode(env, controllers.make_policies(scheme, env, **policy_options(spec, env)),
                                        seed=seed)
    finally:
        env.close()
    rates = np.mean([s.session_throughput_bps for s in trace.snapshots[-window:]], axis=0)
    return {"scenario": name, "seed": seed, "run_utility": floored_log_utility(rates),
            "rates_bps": [float(r) for r in rates], "end": end_state_of(trace.snapshots[-1], scenario)}


def split_one(job: tuple[dict[str, Any], float]) -> dict[str, Any]:
    from decomposition.reference.gap_split import split_gap
    from swarm_env import scenarios

    record, reference = job
    scenario = scenarios.get(record["scenario"])
    split = split_gap(scenario, record["seed"], record["end"], record["run_utility"], reference)
    return {"scenario": record["scenario"], "seed": record["seed"], "utility": split.utility, "parts": split.parts,
            "delta": split.delta(len(scenario.sessions)), "rates_bps": record["rates_bps"],
            "end_paths": [None if p is None else list(p) for p in record["end"].paths]}


def t_interval(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half-width of the 95 % t interval; 0 for one value)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return float(x.mean()), 0.0
    return float(x.mean()), float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Per seed and per scenario mean: U_run, U_ref, δ and the four parts of the gap."""
    lines = ["| scenario | seed | U run | U ref | δ | rates | powers | bands | routes |", "|" + "---|" * 9]
    for name in dict.fromkeys(r["scenario"] for r in rows):
        mine = [r for r in rows if r["scenario"] == name]
        for r in mine:
            u, p = r["utility"], r["parts"]
            lines.append(f"| {name} | {r['seed']} | {u['run']:.2f} | {u['reference']:.2f} | {r['delta']:.1%} | "
                         + " | ".join(f"{p[k]:.2f}" for k in PARTS) + " |")
        cells = [t_interval([r["utility"]["run"] for r in mine]), t_interval([r["utility"]["reference"] for r in mine])]
        parts = [t_interval([r["parts"][k] for r in mine]) for k in PARTS]
        s_count = len(mine[0]["rates_bps"])
        delta = math.exp((cells[1][0] - cells[0][0]) / s_count) - 1.0
        lines.append(f"| **{name}** | mean of {len(mine)} | {cells[0][0]:.2f} ± {cells[0][1]:.2f} | "
                     f"{cells[1][0]:.2f} | {delta:.1%} (of the means) | "
                     + " | ".join(f"{m:.2f} ± {h:.2f}" for m, h in parts) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.gap_split", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--scheme", default="swarmcontrol")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--periods", type=int, default=60)
    parser.add_argument("--window", type=int, default=None, help="final periods averaged (default: a third)")
    parser.add_argument("--options", default="{}", help="the scheme's options as a JSON object")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    problem = _check(args)
    if problem:
        parser.error(problem)
    from tqdm import tqdm

    from experiments.reference_gap import references
    from swarm_env.files import atomic_write_text

    window = args.window or max(1, args.periods // 3)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    out = args.out or Path("results/gap_split")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, args.scheme, seed, args.periods, window, args.options) for name in args.scenarios for seed in seeds]
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        records = list(tqdm(pool.map(run_one, jobs), total=len(jobs), desc="runs", disable=args.no_progress))
        refs = references(args.scenarios, seeds, motion=True, out_dir=out)
        splits = []
        for record in records:
            ref = refs.get(f"{record['scenario']}/{record['seed']}", {})
            if "utility" in ref:
                splits.append((record, float(ref["utility"])))
        rows = list(tqdm(pool.map(split_one, splits), total=len(splits), desc="splits", disable=args.no_progress))
    skipped = len(records) - len(rows)
    table = format_table(rows)
    print(table)
    if skipped:
        print(f"{skipped} run(s) without a reference (a session with no candidate route) left out")
    atomic_write_text(out / "gap_split.json", json.dumps({"argv": list(sys.argv), "rows": rows}, indent=1))
    return 0


def _check(args: argparse.Namespace) -> str | None:
    from experiments.spec import UsageError, check_choice, check_scenarios, controller_names, resolve_scenario

    if args.seeds < 1 or args.periods < 1:
        return f"--seeds/--periods: got {args.seeds}/{args.periods}; allowed: >= 1"
    try:
        if not isinstance(json.loads(args.options), dict):
            raise ValueError
    except ValueError:
        return f"--options: got {args.options!r}; allowed: a JSON object of the scheme's options"
    try:
        check_choice("--scheme", [args.scheme], controller_names())
        check_scenarios(args.scenarios)
    except UsageError as exc:
        return str(exc)
    for name in args.scenarios:
        if resolve_scenario(name).channel.mac != "fdm":
            return f"--scenarios: {name!r} is not in the FDM world (the reference needs channel.mac 'fdm')"
    return None


if __name__ == "__main__":
    raise SystemExit(main())
