"""The MAPPO report: baselines and trained models scored by exp(U/S) on evaluation seeds, a table and plots.

    python -m experiments.rl.mappo_report baselines --scenarios toy s3 --root runs/mappo
    python -m experiments.rl.mappo_report table --root runs/mappo [--transfer toy:s3] [--plot]

``baselines`` runs SwarmControl, Best Response, JOTP and No Control on the evaluation seeds (as
``swarmcontrol compare`` does) and caches them in ``<root>/baselines.json`` (atomically; scenarios
already there are kept). ``table`` scores every run folder ``<root>/<scenario>_<algo>/model.pt``
on its scenario's seeds (cached in the run folder's ``final_eval.json``), prints a Markdown table
of mean exp(U/S) with a 95 % t interval and the per-seed values, and with ``--plot`` draws each
run's learning curve (``curve.csv``) with the baselines as horizontal lines (``curve.png``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from experiments.rl.mappo_eval import BASELINE_SCHEMES, EnvOptions, ci95, scheme_geo_means
from swarm_env.files import atomic_path, atomic_write_text

EVAL_SEEDS = (100, 101, 102, 103, 104)
LABELS = {"swarmcontrol": "SwarmControl", "best_response": "Best Response", "jotp": "JOTP",
          "no_control": "No Control"}


def _read(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def baselines(root: Path, scenarios: list[str], seeds: tuple[int, ...] = EVAL_SEEDS,
              schemes: tuple[str, ...] = BASELINE_SCHEMES) -> dict[str, Any]:
    """Per scenario and scheme, exp(U/S) per seed (kbit/s); cached in ``root/baselines.json``."""
    path = root / "baselines.json"
    cache = _read(path)
    for sc in scenarios:
        entry = cache.get(sc, {})
        for scheme in schemes:
            if entry.get(scheme, {}).get("seeds") == list(seeds):
                continue
            values = scheme_geo_means(EnvOptions(sc), scheme, seeds)
            entry[scheme] = {"seeds": list(seeds), "geo_mean_kbps": values}
            cache[sc] = entry
            atomic_write_text(path, json.dumps(cache, indent=2))
            print(f"{sc} {scheme}: {', '.join(f'{v:.2f}' for v in values)}", flush=True)
    return cache


def model_scores(run: Path, scenario: str, seeds: tuple[int, ...] = EVAL_SEEDS) -> list[float]:
    """exp(U/S) per seed of ``run/model.pt`` on ``scenario`` (cached in ``run/final_eval.json``)."""
    path = run / "final_eval.json"
    cache = _read(path)
    model = run / "model.pt"
    stamp = model.stat().st_mtime
    hit = cache.get(scenario)
    if hit and hit.get("seeds") == list(seeds) and hit.get("model_mtime") == stamp:
        return hit["geo_mean_kbps"]
    values = scheme_geo_means(EnvOptions(scenario), "rl", seeds, model=str(model))
    cache[scenario] = {"seeds": list(seeds), "geo_mean_kbps": values, "model_mtime": stamp}
    atomic_write_text(path, json.dumps(cache, indent=2))
    return values


def _cell(values: list[float]) -> str:
    mean, half = ci95(values)
    return f"{mean:.2f} ± {half:.2f}"


def runs_of(root: Path) -> list[tuple[str, str, Path]]:
    """(scenario, algo, folder) of every finished run under ``root``."""
    out = []
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        summary = _read(folder / "summary.json")
        if summary and (folder / "model.pt").is_file():
            out.append((summary["scenario"], summary["algo"], folder))
    return out


def table(root: Path, transfers: list[tuple[str, str]], plot: bool) -> str:
    """The Markdown table (module docstring); draws the plots with ``plot``."""
    base = _read(root / "baselines.json")
    runs = runs_of(root)
    lines = ["| scenario | scheme | exp(U/S) kbit/s, mean ± 95 % CI | per seed (100–104) | % of SwarmControl | "
             "training |", "| --- | --- | ---: | --- | ---: | --- |"]
    scenarios = sorted({sc for sc, _, _ in runs} | {b for _, b in transfers})
    for sc in scenarios:
        ref = base.get(sc, {}).get("swarmcontrol", {}).get("geo_mean_kbps")
        rows: list[tuple[str, list[float], str]] = []
        for scheme in BASELINE_SCHEMES:
            if scheme in base.get(sc, {}):
                rows.append((LABELS[scheme], base[sc][scheme]["geo_mean_kbps"], ""))
        for run_sc, algo, folder in runs:
            summary = _read(folder / "summary.json")
            trained = f"{summary['timesteps']:,} timesteps, {summary['wall_s'] / 60:.1f} min"
            if run_sc == sc:
                rows.append((f"{algo.upper()} (trained on {run_sc})", model_scores(folder, sc), trained))
            elif (run_sc, sc) in transfers:
                rows.append((f"{algo.upper()} (trained on {run_sc}, unchanged)", model_scores(folder, sc), trained))
        for label, values, trained in rows:
            share = f"{100 * sum(values) / sum(ref):.0f} %" if ref else ""
            seeds = ", ".join(f"{v:.2f}" for v in values)
            lines.append(f"| {sc} | {label} | {_cell(values)} | {seeds} | {share} | {trained} |")
    if plot:
        for run_sc, algo, folder in runs:
            plot_curve(folder, base.get(run_sc, {}), f"{algo.upper()} on {run_sc}")
    return "\n".join(lines)


def plot_curve(run: Path, base: dict[str, Any], title: str) -> Path:
    """``run/curve.png``: the evaluated exp(U/S) against timesteps, the baselines as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with (run / "curve.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["eval_geo_mean_kbps"]]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([int(r["timesteps"]) for r in rows], [float(r["eval_geo_mean_kbps"]) for r in rows], "o-",
            color="black", label=title)
    for k, (scheme, entry) in enumerate(base.items()):
        values = entry["geo_mean_kbps"]
        ax.axhline(sum(values) / len(values), color=f"C{k}", linestyle="--", label=LABELS.get(scheme, scheme))
    ax.set_xlabel("timesteps (agent steps)")
    ax.set_ylabel("exp(U/S), kbit/s (eval seeds 100–104)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = run / "curve.png"
    with atomic_path(out, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.rl.mappo_report", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("baselines", help="run and cache the baselines")
    b.add_argument("--scenarios", nargs="+", required=True)
    b.add_argument("--root", default="runs/mappo")
    t = sub.add_parser("table", help="print the table of the runs under --root")
    t.add_argument("--root", default="runs/mappo")
    t.add_argument("--transfer", nargs="*", default=[], help="TRAIN:EVAL pairs, e.g. toy:s3")
    t.add_argument("--plot", action="store_true", help="draw curve.png in every run folder")
    args = p.parse_args(argv)
    root = Path(args.root)
    if args.command == "baselines":
        baselines(root, args.scenarios)
        return 0
    pairs = []
    for item in args.transfer:
        if ":" not in item:
            print(f"error: --transfer: got {item!r}; allowed: TRAIN:EVAL, e.g. toy:s3", file=sys.stderr)
            return 2
        a, _, c = item.partition(":")
        pairs.append((a, c))
    print(table(root, pairs, args.plot))
    return 0


if __name__ == "__main__":
    sys.exit(main())
