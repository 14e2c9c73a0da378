"""Every study's command-line options, kept free of heavy imports so ``swarmcontrol <study> --help``
and a bad flag answer at once: this module imports only the standard library and `experiments.paper`
(no numpy, cvxpy, matplotlib, scipy or controllers; a test checks it).

The study modules take their ``DEFAULTS`` and ``add_arguments`` from here; the values that the
heavier modules own (`PHYSICS`, `ENGINES`, `DEFAULT_MIN_SINR_DB`, the descriptions, which are each
study docstring's first line) are restated and a test checks that they agree.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from dataclasses import dataclass

from experiments.paper import PAPER_SESSION_STOP_S

PHYSICS = ("pybullet", "kinematic")  # = swarm_env.environment.config.PHYSICS
ENGINES = ("local", "ray")  # = experiments.engines.ENGINES
DEFAULT_MIN_SINR_DB = 10.0  # = experiments.spec.DEFAULT_MIN_SINR_DB
SCALE_SIZES = (8, 16, 32, 64, 128, 256, 500)

DESCRIPTIONS = {
    "compare": "compare: scenarios × schemes × seeds under one objective — the paper's Figs. 7 and 12.",
    "switch": "switch: objective switching and session stop on Scenario 1 — the paper's Fig. 8.",
    "relay": "relay: the mixed ground/aerial relay network of Scenario 4 under two objectives — the paper's Fig. 9.",
    "flight": "flight: the chamber flights of Scenarios 5 and 6 — the paper's Figs. 10–12.",
    "scale": "scale: throughput and timing as the swarm grows from 8 to 500 drones (kinematic backend).",
}


def default_workers() -> int:
    """= experiments.engines.default_workers: one process per core."""
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Defaults:
    """A study's protocol: quick (the default) and ``--full`` (the paper's)."""

    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: int
    periods: int
    full_seeds: int
    full_periods: int


SCHEMES = ("swarmcontrol", "best_response", "jotp", "no_control")
DEFAULTS = {
    "compare": Defaults(scenarios=("s1", "s2", "s3", "s4", "s5", "s6"), controllers=SCHEMES,
                        seeds=3, periods=60, full_seeds=10, full_periods=180),
    "switch": Defaults(scenarios=("s1",), controllers=("swarmcontrol",), seeds=1, periods=120, full_seeds=1,
                       full_periods=360),
    "relay": Defaults(scenarios=("s4",), controllers=("swarmcontrol",), seeds=3, periods=120, full_seeds=10,
                      full_periods=240),
    "flight": Defaults(scenarios=("s5", "s6"), controllers=SCHEMES, seeds=3, periods=120, full_seeds=10,
                       full_periods=120),
    "scale": Defaults(scenarios=(), controllers=SCHEMES, seeds=1, periods=20, full_seeds=3, full_periods=60),
}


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


def add_compare_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, DEFAULTS["compare"])
    parser.add_argument("--objective", default="max_log_rate", help="max_log_rate, min_power or max_sum_rate")
    add_min_sinr_argument(parser)


def add_switch_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, DEFAULTS["switch"])
    parser.add_argument("--objectives", nargs=2, default=["max_log_rate", "min_power"],
                        help="the two objectives compared (and switched between, first → second)")
    parser.add_argument("--stop-session", type=int, default=0, help="index of the session stopped (0 = session 1)")
    parser.add_argument("--stop-s", type=float, default=None,
                        help=f"when it stops (s; default half the run, --full: {PAPER_SESSION_STOP_S:.0f})")
    parser.add_argument("--switch-s", type=float, default=None,
                        help="when the live run switches objective (s; default half the run)")
    parser.add_argument("--no-live-switch", action="store_true", help="skip the live objective-switch run")
    add_min_sinr_argument(parser)


def add_relay_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, DEFAULTS["relay"])
    parser.add_argument("--objectives", nargs="+", default=["max_log_rate", "min_power"],
                        help="objectives compared (the first is the reference of the gains)")
    add_min_sinr_argument(parser)


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, DEFAULTS["flight"])
    parser.add_argument("--objective", default="max_log_rate", help="max_log_rate, min_power or max_sum_rate")
    add_min_sinr_argument(parser)


def add_scale_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, DEFAULTS["scale"])
    parser.add_argument("--sizes", nargs="+", type=int, default=list(SCALE_SIZES),
                        help=f"swarm sizes in drones (default {' '.join(map(str, SCALE_SIZES))})")
    parser.add_argument("--max-seconds", type=float, default=300.0,
                        help="wall-time budget of one run (s); larger sizes of a scheme that hit it are skipped")


ADD_ARGUMENTS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    "compare": add_compare_arguments,
    "switch": add_switch_arguments,
    "relay": add_relay_arguments,
    "flight": add_flight_arguments,
    "scale": add_scale_arguments,
}
