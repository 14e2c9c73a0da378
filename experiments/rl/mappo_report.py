"""The MAPPO report: baselines and trained models scored by exp(U/S) on evaluation seeds, a table and plots.

    python -m experiments.rl.mappo_report baselines --scenarios toy s3 --root runs/mappo
    python -m experiments.rl.mappo_report table --root runs/mappo --transfer toy:s3 --plot --write docs/rl

``baselines`` runs SwarmControl, Best Response, JOTP and No Control on the evaluation seeds (as
``swarmcontrol compare`` does) and caches them in ``<root>/baselines.json`` (atomically; scenarios
already there are kept). ``table`` runs the missing baselines, scores every run folder
``<root>/<name>/model.pt`` (and its untrained ``checkpoints/model_0.pt``) on its scenario's seeds and
on the ``--transfer`` scenarios (cached in the run folder's ``final_eval.json``), and prints a
Markdown table: mean exp(U/S) with a 95 % t interval, the per-seed values, the share of
SwarmControl's mean and the paired per-seed difference to SwarmControl (same seeds) with its 95 %
interval. ``--plot`` draws each run's learning curve (``curve.csv``: the trainer's evaluations, on
the run's own ``eval_seeds``, which the table's seeds should not include) with the baselines as
horizontal lines; ``--write DIR`` also writes ``mappo_table.md``, ``mappo_results.json`` and the
curves there (the docs' figures).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from experiments.doc_blocks import check_block, replace_block
from experiments.rl.mappo_eval import BASELINE_SCHEMES, EnvOptions, ci95, scheme_geo_means
from swarm_env.files import atomic_path, atomic_write_text

EVAL_SEEDS = (100, 101, 102, 103, 104)
LABELS = {"swarmcontrol": "SwarmControl", "best_response": "Best Response", "jotp": "JOTP",
          "no_control": "No Control"}


def _read(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def _seed_key(seeds: tuple[int, ...]) -> str:
    return ",".join(str(int(v)) for v in seeds)


def baselines(root: Path, scenarios: list[str], seeds: tuple[int, ...] = EVAL_SEEDS,
              schemes: tuple[str, ...] = BASELINE_SCHEMES) -> dict[str, Any]:
    """Per scenario and scheme, exp(U/S) per seed (kbit/s) on ``seeds``: ``{sc: {scheme: {"seeds",
    "geo_mean_kbps"}}}``, cached per seed list in ``root/baselines.json`` (atomically; other seed lists
    and scenarios already there are kept)."""
    path = root / "baselines.json"
    cache = _read(path)
    key = _seed_key(seeds)
    out: dict[str, Any] = {}
    for sc in scenarios:
        entry = cache.setdefault(key, {}).setdefault(sc, {})
        for scheme in schemes:
            if scheme not in entry:
                entry[scheme] = scheme_geo_means(EnvOptions(sc), scheme, seeds)
                root.mkdir(parents=True, exist_ok=True)
                atomic_write_text(path, json.dumps(cache, indent=2))
                print(f"{sc} {scheme}: {', '.join(f'{v:.2f}' for v in entry[scheme])}", flush=True)
        out[sc] = {scheme: {"seeds": list(seeds), "geo_mean_kbps": entry[scheme]} for scheme in schemes}
    return out


def model_scores(run: Path, scenario: str, seeds: tuple[int, ...] = EVAL_SEEDS, model: str = "model.pt"
                 ) -> list[float]:
    """exp(U/S) per seed of ``run/<model>`` on ``scenario`` (cached in ``run/final_eval.json``)."""
    path = run / "final_eval.json"
    cache = _read(path)
    file = run / model
    stamp = file.stat().st_mtime
    key = f"{scenario}:{model}"
    hit = cache.get(key)
    if hit and hit.get("seeds") == list(seeds) and hit.get("model_mtime") == stamp:
        return hit["geo_mean_kbps"]
    values = scheme_geo_means(EnvOptions(scenario), "rl", seeds, model=str(file))
    cache[key] = {"seeds": list(seeds), "geo_mean_kbps": values, "model_mtime": stamp}
    atomic_write_text(path, json.dumps(cache, indent=2))
    return values


def _cell(values: list[float]) -> str:
    mean, half = ci95(values)
    return f"{mean:.2f} ± {half:.2f}" if half == half else f"{mean:.2f}"


def _paired(values: list[float], ref: list[float] | None) -> tuple[str, str]:
    """(% of the reference's mean, the paired per-seed difference mean ± 95 % CI) against ``ref``."""
    if not ref or len(ref) != len(values):
        return "", ""
    share = f"{100 * sum(values) / sum(ref):.0f} %"
    return share, _cell([v - r for v, r in zip(values, ref, strict=True)])


def best_checkpoint(run: Path) -> tuple[str, int, float] | None:
    """(checkpoint relative to ``run``, its timesteps, its validation score) of the evaluated
    checkpoint with the highest exp(U/S) on the run's own ``eval_seeds`` (early stopping on
    validation seeds; the report then scores it on its own, disjoint seeds), None without one."""
    path = run / "curve.csv"
    if not path.is_file():
        return None
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval_geo_mean_kbps")]
    best = None
    for r in rows:
        t, score = int(r["timesteps"]), float(r["eval_geo_mean_kbps"])
        name = f"checkpoints/model_{t}.pt"
        if (run / name).is_file() and (best is None or score > best[2]):
            best = (name, t, score)
    return best


def run_label(folder: Path, algo: str) -> str:
    """The run's scheme name: MAPPO/IPPO, with ", messages zeroed" for the communication ablation."""
    options = _read(folder / "config.json").get("rl_options", {})
    return algo.upper() + (", messages zeroed" if options.get("messages") == "zeroed" else "")


def runs_of(root: Path) -> list[tuple[str, str, Path]]:
    """(scenario, algo, folder) of every finished run under ``root``."""
    out = []
    for folder in sorted(root.iterdir()) if root.is_dir() else []:
        summary = _read(folder / "summary.json")
        if summary and (folder / "model.pt").is_file():
            out.append((summary["scenario"], summary["algo"], folder))
    return out


def results(root: Path, transfers: list[tuple[str, str]], seeds: tuple[int, ...] = EVAL_SEEDS,
            select_best: bool = False) -> list[dict[str, Any]]:
    """One record per (scenario, scheme): per-seed exp(U/S), and the run it came from for a model;
    with ``select_best`` also each run's best checkpoint on its validation seeds (`best_checkpoint`)."""
    base = baselines(root, sorted({sc for sc, _, _ in runs_of(root)} | {b for _, b in transfers}), seeds)
    runs = runs_of(root)
    out: list[dict[str, Any]] = []
    for sc in sorted(base):
        for scheme in BASELINE_SCHEMES:
            if scheme in base[sc]:
                values = base[sc][scheme]["geo_mean_kbps"]
                out.append({"scenario": sc, "scheme": LABELS[scheme], "geo_mean_kbps": values})
        for run_sc, algo, folder in runs:
            if run_sc != sc and (run_sc, sc) not in transfers:
                continue
            summary = _read(folder / "summary.json")
            trained = {"run": str(folder), "timesteps": summary["timesteps"], "wall_min": summary["wall_s"] / 60}
            how = f"trained on {run_sc}" + ("" if run_sc == sc else ", unchanged")
            out.append({"scenario": sc, "scheme": f"{run_label(folder, algo)} ({how})",
                        "geo_mean_kbps": model_scores(folder, sc, seeds), **trained})
            best = best_checkpoint(folder) if select_best else None
            if best is not None and run_sc == sc:
                name, t, score = best
                out.append({"scenario": sc, "geo_mean_kbps": model_scores(folder, sc, seeds, name), "run": str(folder),
                            "scheme": f"{run_label(folder, algo)} (best on validation seeds, timestep {t:,})",
                            "timesteps": t, "validation_kbps": score})
            if (folder / "checkpoints" / "model_0.pt").is_file():
                out.append({"scenario": sc, "scheme": f"{run_label(folder, algo)} untrained (timestep 0)",
                            "geo_mean_kbps": model_scores(folder, sc, seeds, "checkpoints/model_0.pt"),
                            "run": str(folder), "timesteps": 0})
    return out


def table(records: list[dict[str, Any]], seeds: tuple[int, ...] = EVAL_SEEDS) -> str:
    """The Markdown table of `results`: mean ± 95 % t interval over seeds, and paired against SwarmControl."""
    lines = [f"| scenario | scheme | exp(U/S) kbit/s, mean ± 95 % CI | per seed ({', '.join(map(str, seeds))}) | "
             "% of SwarmControl | paired Δ vs SwarmControl, kbit/s | training |",
             "| --- | --- | ---: | --- | ---: | ---: | --- |"]
    ref = {r["scenario"]: r["geo_mean_kbps"] for r in records if r["scheme"] == LABELS["swarmcontrol"]}
    for r in records:
        values = r["geo_mean_kbps"]
        share, delta = _paired(values, ref.get(r["scenario"])) if r["scheme"] != LABELS["swarmcontrol"] else ("", "")
        trained = f"{r['timesteps']:,} timesteps, {r['wall_min']:.1f} min" if "wall_min" in r else ""
        per_seed = ", ".join(f"{v:.2f}" for v in values)
        lines.append(f"| {r['scenario']} | {r['scheme']} | {_cell(values)} | {per_seed} | {share} | {delta} | "
                     f"{trained} |")
    return "\n".join(lines)


def plot_curve(run: Path, base: dict[str, Any], title: str, out: Path | None = None) -> Path:
    """The learning curve: the evaluated exp(U/S) (deterministic actor, the run's ``eval_seeds``) and the
    stochastic rollouts' mean episode return against timesteps, the baselines as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with (run / "curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    seeds = _read(run / "config.json").get("eval_seeds", [])
    evals = [r for r in rows if r["eval_geo_mean_kbps"]]
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=(2, 1))
    ax.plot([int(r["timesteps"]) for r in evals], [float(r["eval_geo_mean_kbps"]) for r in evals], "o-",
            color="black", label=f"{title} (deterministic, seeds {', '.join(map(str, seeds))})")
    for k, scheme in enumerate(BASELINE_SCHEMES):
        if scheme in base:
            values = base[scheme]["geo_mean_kbps"]
            ax.axhline(sum(values) / len(values), color=f"C{k}", linestyle="--", label=LABELS[scheme])
    ax.set_ylabel("exp(U/S), kbit/s")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    train_rows = [r for r in rows if r["mean_episode_return"]]
    ax2.plot([int(r["timesteps"]) for r in train_rows], [float(r["mean_episode_return"]) for r in train_rows],
             color="C7", linewidth=0.8)
    ax2.set_xlabel("timesteps (agent steps)")
    ax2.set_ylabel("training return\n(stochastic)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    out = out or run / "curve.png"
    with atomic_path(out, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


def curve_baselines(root: Path, run: Path, scenario: str) -> dict[str, Any]:
    """The baselines on the run's own evaluation seeds (those its learning curve was scored on)."""
    seeds = tuple(int(v) for v in _read(run / "config.json").get("eval_seeds", EVAL_SEEDS))
    return baselines(root, [scenario], seeds)[scenario]


def plot_runs(root: Path, folder: Path | None = None) -> list[Path]:
    """Every run's learning curve, into the run folder or (named by run) into ``folder``."""
    out = []
    for sc, algo, run in runs_of(root):
        target = None if folder is None else folder / f"mappo_{run.name}_curve.png"
        out.append(plot_curve(run, curve_baselines(root, run, sc), f"{run_label(run, algo)} on {sc}", target))
    return out


def paired_runs(root: Path, pairs: list[tuple[str, str]], seeds: tuple[int, ...]) -> str:
    """Markdown lines: run A − run B on A's scenario, per-seed paired differences with a 95 % t interval
    (the messages-on vs messages-zeroed comparison)."""
    lines = []
    for a, b in pairs:
        run_a, run_b = root / a, root / b
        for run in (run_a, run_b):
            if not (run / "model.pt").is_file():
                raise FileNotFoundError(f"--pair: {run} has no model.pt; allowed: run folders under {root}")
        sc = _read(run_a / "summary.json")["scenario"]
        va, vb = model_scores(run_a, sc, seeds), model_scores(run_b, sc, seeds)
        lines.append(f"- {a} − {b} on {sc}, exp(U/S) kbit/s per seed paired ({len(seeds)} seeds): "
                     f"{_cell([x - y for x, y in zip(va, vb, strict=True)])} ({_cell(va)} vs {_cell(vb)})")
    return "\n".join(lines)


def write_docs(folder: Path, root: Path, records: list[dict[str, Any]], text: str) -> None:
    """``mappo_results.json``, ``mappo_table.md`` and ``mappo_<run>_curve.png`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "mappo_results.json", json.dumps(records, indent=2))
    atomic_write_text(folder / "mappo_table.md", text + "\n")
    plot_runs(root, folder)


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds: got {text!r}; allowed: comma-separated integers") from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.rl.mappo_report", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("baselines", help="run and cache the baselines")
    b.add_argument("--scenarios", nargs="+", required=True)
    b.add_argument("--root", default="runs/mappo")
    b.add_argument("--seeds", type=_seeds, default=EVAL_SEEDS, help="evaluation seeds (100,101,102,103,104)")
    t = sub.add_parser("table", help="print the table of the runs under --root")
    t.add_argument("--root", default="runs/mappo")
    t.add_argument("--seeds", type=_seeds, default=EVAL_SEEDS, help="evaluation seeds (100,101,102,103,104)")
    t.add_argument("--transfer", nargs="*", default=[], help="TRAIN:EVAL pairs, e.g. toy:s3")
    t.add_argument("--plot", action="store_true", help="draw curve.png in every run folder")
    t.add_argument("--write", help="also write the table, the records and the curves into this folder (docs/rl)")
    t.add_argument("--best", action="store_true", help="also score each run's checkpoint with the best "
                                                        "validation score (its curve's eval seeds)")
    t.add_argument("--pair", nargs="*", default=[], help="RUN_A:RUN_B run folders (names under --root) to "
                                                          "compare paired per seed, e.g. toy_fdm_mappo:toy_fdm_zeroed")
    t.add_argument("--doc", help="replace the generated block 'mappo' of this Markdown file (docs/rl.md) "
                                 "with the table and the command that made it")
    args = p.parse_args(argv)
    root = Path(args.root)
    if args.command == "baselines":
        baselines(root, args.scenarios, args.seeds)
        return 0
    pairs = []
    for item in args.transfer:
        if ":" not in item:
            print(f"error: --transfer: got {item!r}; allowed: TRAIN:EVAL, e.g. toy:s3", file=sys.stderr)
            return 2
        a, _, c = item.partition(":")
        pairs.append((a, c))
    run_pairs = []
    for item in args.pair:
        if ":" not in item:
            print(f"error: --pair: got {item!r}; allowed: RUN_A:RUN_B", file=sys.stderr)
            return 2
        a, _, c = item.partition(":")
        run_pairs.append((a, c))
    if args.doc:
        try:
            check_block(Path(args.doc), "mappo")  # before the checkpoints are scored
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    records = results(root, pairs, args.seeds, select_best=args.best)
    text = table(records, args.seeds)
    if run_pairs:
        text += "\n\n" + paired_runs(root, run_pairs, args.seeds)
    print(text)
    if args.plot:
        plot_runs(root)
    if args.write:
        write_docs(Path(args.write), root, records, text)
    if args.doc:
        command = "python -m experiments.rl.mappo_report " + " ".join(argv if argv is not None else sys.argv[1:])
        replace_block(Path(args.doc), "mappo", f"Generated by `{command}`:\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
