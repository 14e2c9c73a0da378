"""Arguments every study shares, resolved against each study's own defaults (their definitions: `options`)."""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from typing import Any

from experiments.episode import DIRECTIVE_SCHEMES
from experiments.spec import (
    UsageError,
    check_choice,
    check_layers,
    check_scenarios,
    controller_names,
    file_digest,
)
from experiments.stats import bootstrap_method_line
from experiments.studies.options import Defaults
from swarm_env.environment.config import PHYSICS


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
        digest = file_digest(model_file(args.model))
    layers = tuple(args.layers or ())
    check_layers(layers)
    return Sweep(scenarios, controllers, tuple(range(args.first_seed, args.first_seed + seeds)), periods, window,
                 args.physics, args.model, digest, layers)


def model_file(model: str) -> str:
    """The file whose bytes decide the ``rl`` scheme's actions (an RLlib folder: its exported actor)."""
    if os.path.isdir(model):
        from controllers.rllib_policy import EXPORT_FILE, checkpoint_folder

        try:
            return str(checkpoint_folder(model) / EXPORT_FILE)
        except ValueError as err:
            raise UsageError(f"--{err}") from None
    if not os.path.isfile(model):
        raise UsageError(f"--model: got {model!r}; allowed: an existing model file (a zip from swarmcontrol train, "
                         "a MAPPO model.pt) or an RLlib run folder")
    return model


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
