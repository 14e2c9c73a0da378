"""The ``swarmcontrol`` command (also ``python -m experiments``): the paper's experiments by name.

    swarmcontrol                       # = swarmcontrol compare: s1–s6 × 4 schemes × 3 seeds, 60 periods
    swarmcontrol compare --full        # the paper's protocol: 10 seeds, 180 periods
    swarmcontrol switch | relay | flight | scale
    swarmcontrol list                  # scenarios, controllers, objectives
    swarmcontrol train ...             # the RL trainer (experiments.train), needs the 'rl' extra

Every sweep writes ``runs/``, ``runs.csv``, ``steps.csv``, ``manifest.json``, ``REPORT.md`` and
PNG plots into ``--out`` (default ``results/<study>``); ``--resume`` skips runs already finished.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from experiments.studies import STUDIES, TITLES

if TYPE_CHECKING:
    from experiments.engines import SweepOutcome
    from experiments.spec import RunSpec
    from experiments.store import ResultStore

# Heavy modules (the controllers and cvxpy, numpy, matplotlib, the engines) are imported inside the
# commands that use them, so ``swarmcontrol --help`` stays well under a second.
EXIT_OK, EXIT_RUNS_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
COMMANDS = (*TITLES, "list", "train")


def _parser(studies: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The command line; only the ``studies`` named (default: all) get their options, which imports them."""
    parser = argparse.ArgumentParser(
        prog="swarmcontrol", description="Run the SwarmControl paper's experiments and write a report folder. "
        "With no command: compare (the paper's main comparison on the defaults).")
    sub = parser.add_subparsers(dest="command", metavar="{" + ",".join(COMMANDS) + "}")
    selected = set(TITLES if studies is None else studies)
    for name, title in TITLES.items():
        p = sub.add_parser(name, help=title)
        if name in selected:
            _add_study_arguments(p, name)
    sub.add_parser("list", help="scenarios, controllers, objectives and experiments")
    sub.add_parser("train", help="train an RL policy (experiments.train; the 'rl' extra)", add_help=False)
    return parser


def _add_study_arguments(p: argparse.ArgumentParser, name: str) -> None:
    """The study's options from `experiments.studies.options` (light: ``<study> --help`` imports no study)."""
    from experiments.studies.options import ADD_ARGUMENTS, DESCRIPTIONS, ENGINES, default_workers

    p.description = DESCRIPTIONS[name]
    ADD_ARGUMENTS[name](p)
    p.add_argument("--out", default=None, help=f"output folder (default results/{name})")
    p.add_argument("--workers", type=int, default=None,
                   help=f"parallel processes or Ray tasks (default: cores = {default_workers()})")
    p.add_argument("--engine", default="local", help=f"{', '.join(ENGINES)} (ray needs the 'ray' extra)")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    p.add_argument("--resume", action="store_true", help="keep finished runs in --out and run only the others")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _list() -> int:
    import swarm_env
    from experiments.spec import controller_names
    from swarm_env.environment.config import OBJECTIVES

    print("scenarios:")
    for name in swarm_env.scenarios.names():
        first = swarm_env.scenarios.describe(name).strip().splitlines()[0]
        print(f"  {name:10s} {first}")
    print("  swarm<N>   a generated N-drone grid swarm (swarm_env.scenarios.swarm(N))")
    print("controllers:")
    for name in controller_names():
        print(f"  {name}")
    if "rl" not in controller_names():
        print("  (rl: not registered; install the 'rl' extra)")
    print("objectives:")
    for name in OBJECTIVES:
        print(f"  {name}")
    print("experiments:")
    for name, study in STUDIES.items():
        print(f"  {name:10s} {study.TITLE}")
    return EXIT_OK


def _train(argv: list[str]) -> int:
    """Forward to ``experiments.train.main(argv)``, imported only now (it needs torch)."""
    try:
        train = importlib.import_module("experiments.train")
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        print(f"swarmcontrol train: cannot import the trainer ({missing} is missing). Install the 'rl' extra: "
              f"pip install torch==2.13.0 && pip install -e '.[rl]'", file=sys.stderr)
        return EXIT_USAGE
    result = train.main(argv)
    return int(result) if isinstance(result, int) else EXIT_OK


def _sweep(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from experiments.engines import check_engine, default_workers
    from experiments.report import write_report
    from experiments.spec import UsageError
    from experiments.store import ResultStore

    study = STUDIES[args.command]
    check_engine(args.engine, args.workers)
    out_dir = Path(args.out or Path("results") / args.command)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out: got {str(out_dir)!r}, a file; allowed: a folder (new or from an earlier sweep)")
    sweep, specs = study.build_specs(args)
    store = ResultStore(out_dir)
    command = ["swarmcontrol", *argv]
    store.write_manifest(specs, command, {"study": args.command, "engine": args.engine,
                                         "workers": args.workers or default_workers()})
    started = time.perf_counter()
    print(f"{args.command}: {len(specs)} runs → {out_dir}", file=sys.stderr)
    previous = _stop_on_sigterm()
    try:
        outcome = _run_waves(study, specs, store, args)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs are saved in {store.runs_dir}; rerun with --resume to finish",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    wall_s = time.perf_counter() - started
    records = store.load_runs(specs)
    if not records:  # a report of nothing but "n/a" would only hide the failures
        first = next(iter(outcome.errors.values()), "no run finished").splitlines()[0]
        print(f"{args.command}: {_outcome_line(outcome, len(specs), wall_s)} No run finished, so no report was "
              f"written. First error: {first}", file=sys.stderr)
        return EXIT_RUNS_FAILED
    tables = store.write_tables(records)
    body, plots = study.report(records, sweep, args, out_dir)
    line = _outcome_line(outcome, len(specs), wall_s)
    revisions = sorted({str(r["summary"].get("git_revision")) for r in records})
    if len(revisions) > 1:
        line += (f" The runs were made at {len(revisions)} git revisions (the checkout changed during the sweep or "
                 f"between resumed sweeps; see git_revision in runs.csv).")
    report = write_report(out_dir, study.TITLE, command, study.protocol(sweep, args), body,
                          [*plots, *tables, store.out_dir / "manifest.json"], outcome.errors, line)
    print(f"{line}\nreport: {report}", file=sys.stderr)
    return EXIT_RUNS_FAILED if outcome.errors else EXIT_OK


def execute(spec: RunSpec) -> dict[str, Any]:
    """Run one spec: `experiments.episode.execute`, imported on first use (it loads the controllers)."""
    from experiments.episode import execute as run

    return run(spec)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _stop_on_sigterm() -> object:
    """Treat SIGTERM (a killed job, a preempted machine) like Ctrl-C: save what finished, then stop."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _interrupt)


def _run_waves(study: object, specs: list, store: ResultStore, args: argparse.Namespace) -> SweepOutcome:
    """All specs at once, or wave by wave where the study plans waves (``waves``/``prune``, e.g. scale)."""
    from experiments.engines import SweepOutcome, run_specs

    waves = study.waves(specs) if hasattr(study, "waves") else [specs]
    total = SweepOutcome()
    args.skipped_runs = {}
    for wave in waves:
        if hasattr(study, "prune"):
            wave, skipped = study.prune(wave, store.load_runs(specs))
            args.skipped_runs.update(skipped)
        outcome = run_specs(wave, store, execute, workers=args.workers, engine=args.engine, resume=args.resume,
                            ray_address=args.ray_address, progress=not args.no_progress)
        total.executed += outcome.executed
        total.skipped += outcome.skipped
        total.errors.update(outcome.errors)
    return total


def _outcome_line(outcome: SweepOutcome, total: int, wall_s: float) -> str:
    return (f"{total} runs: {len(outcome.executed)} executed, {len(outcome.skipped)} already finished (resumed), "
            f"{len(outcome.errors)} failed; sweep wall time {wall_s:.0f} s.")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``swarmcontrol``; returns the exit status (2 for bad arguments)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "train":
        return _train(argv[1:])
    if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["compare", *argv]
    parser = _parser([argv[0]] if argv[0] in TITLES else [])
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed the message
        return int(exc.code or 0) if exc.code in (0, None) else EXIT_USAGE
    if args.command == "list":
        return _list()
    from experiments.spec import UsageError

    try:
        return _sweep(args, argv)
    except UsageError as exc:
        print(f"swarmcontrol {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
