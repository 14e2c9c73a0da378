"""Arguments every study shares, resolved against each study's own defaults."""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from typing import Any

from experiments.episode import DIRECTIVE_SCHEMES
from experiments.spec import (
    DEFAULT_MIN_SINR_DB,
    UsageError,
    check_choice,
    check_layers,
    check_scenarios,
    controller_names,
    file_digest,
)
from experiments.stats import bootstrap_method_line
from swarm_env.environment.config import PHYSICS


@dataclass(frozen=True)
class Defaults:
    """A study's protocol: quick (the default) and ``--full`` (the paper's)."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: int
    periods: int
    full_seeds: int
    full_periods: int


def add_sweep_arguments(parser: argparse.ArgumentParser, defaults: Defaults) -> None:
    parser.add_argument("--scenarios", nargs="+", default=None,
                        help=f"scenario names (default: {' '.join(defaults.scenarios)})")
    parser.add_argument("--controllers", nargs="+", default=None,
                        help=f"schemes (default: {' '.join(defaults.controllers)})")
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"seeds per configuration (default {defaults.seeds}; --full: {defaults.full_seeds})")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds run first-seed .. first-seed+seeds-1")
    parser.add_argument("--periods", type=int, default=None,
                        help=f"control periods per run, 1 s each (default {defaults.periods}; "
                             f"--full: {defaults.full_periods})")
    parser.add_argument("--window", type=int, default=None,
                        help="final periods the metrics average over (default: a third of the periods)")
    parser.add_argument("--full", action="store_true", help="the paper's protocol (more seeds, longer runs)")
    parser.add_argument("--physics", default="kinematic",
                        help=f"flight backend: {', '.join(PHYSICS)} (default kinematic)")
    parser.add_argument("--model", default=None, help="trained model for the 'rl' scheme (a path)")
    parser.add_argument("--layers", nargs="+", default=None,
                        help="layers SwarmControl's directive optimizes (default: motion physical network "
                             "transport where nodes may fly, else physical network transport)")


def add_min_sinr_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--min-sinr-db", type=float, default=DEFAULT_MIN_SINR_DB,
                        help=f"SINR floor γ that min_power keeps on active links (dB, default {DEFAULT_MIN_SINR_DB:g}: "
                             "where GMSK links deliver most packets)")


@dataclass(frozen=True)
class Sweep:
    """Resolved sweep axes."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    periods: int
    window: int
    physics: str
    model: str | None
    model_digest: str | None = None
    layers: tuple[str, ...] = ()


def resolve(args: argparse.Namespace, defaults: Defaults) -> Sweep:
    """Apply defaults and check every value, failing fast with the allowed values."""
    scenarios = tuple(args.scenarios or defaults.scenarios)
    check_scenarios(list(scenarios))
    controllers = tuple(args.controllers or defaults.controllers)
    check_choice("--controllers", list(controllers), controller_names(),
                 "" if "rl" in controller_names() else " (rl: install the 'rl' extra and register its policy)")
    seeds = args.seeds if args.seeds is not None else (defaults.full_seeds if args.full else defaults.seeds)
    if seeds < 1:
        raise UsageError(f"--seeds: got {seeds}; allowed: an integer >= 1")
    if args.first_seed < 0:
        raise UsageError(f"--first-seed: got {args.first_seed}; allowed: an integer >= 0 (random seeds are "
                         "non-negative)")
    min_sinr_db = getattr(args, "min_sinr_db", None)  # the studies with add_min_sinr_argument
    if min_sinr_db is not None and not math.isfinite(min_sinr_db):
        raise UsageError(f"--min-sinr-db: got {min_sinr_db}; allowed: a finite number of dB")
    periods = args.periods if args.periods is not None else (defaults.full_periods if args.full
                                                             else defaults.periods)
    if periods < 1:
        raise UsageError(f"--periods: got {periods}; allowed: an integer >= 1")
    window = args.window if args.window is not None else max(1, periods // 3)
    if not 1 <= window <= periods:
        raise UsageError(f"--window: got {window}; allowed: an integer in [1, {periods}] (--periods)")
    check_choice("--physics", [args.physics], PHYSICS)
    if "rl" in controllers and args.model is None:
        raise UsageError("--model: got nothing; allowed: the path of a trained model (needed by the 'rl' scheme)")
    digest = None
    if "rl" in controllers:
        if not os.path.isfile(args.model):
            raise UsageError(f"--model: got {args.model!r}; allowed: an existing model file (a zip from "
                             "swarmcontrol train)")
        digest = file_digest(args.model)
    layers = tuple(args.layers or ())
    check_layers(layers)
    return Sweep(scenarios, controllers, tuple(range(args.first_seed, args.first_seed + seeds)), periods, window,
                 args.physics, args.model, digest, layers)


def protocol_lines(sweep: Sweep, extra: list[str] | None = None) -> list[str]:
    lines = [
        f"scenarios: {', '.join(sweep.scenarios)}; schemes: {', '.join(sweep.controllers)}; "
        f"seeds: {', '.join(map(str, sweep.seeds))}",
        f"{sweep.periods} control periods of 1 s per run, {sweep.physics} flight backend",
        f"throughput: mean network throughput (sum over sessions delivered to the destinations) over the "
        f"last {sweep.window} periods",
        bootstrap_method_line(),
    ]
    return lines + (extra or [])


def common_fields(sweep: Sweep, controller: str) -> dict[str, Any]:
    return {"periods": sweep.periods, "physics": sweep.physics, "window": sweep.window,
            "model": sweep.model if controller == "rl" else None,
            "model_digest": sweep.model_digest if controller == "rl" else None,
            "layers": sweep.layers if controller in DIRECTIVE_SCHEMES else ()}
