"""What one run is: a frozen, hashable description that a worker process can rebuild the run from.

A `RunSpec` names everything that changes the outcome (scenario, controller, seed, periods, physics,
objective, directive layers, session stops, objective switches, model path). Its `key` (readable
prefix + hash of all fields) identifies a finished run on disk, which is what ``--resume`` skips.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import asdict, dataclass, field
from typing import Any

import controllers
import swarm_env
from decomposition.directive import LAYERS
from swarm_env.environment.config import OBJECTIVES, PHYSICS
from swarm_env.scenario import Scenario

GENERATED_SWARM = re.compile(r"^swarm(\d+)$")
# min_power needs a SINR floor γ. At 5 dB the GMSK links (2 samples/symbol) lose most packets and a
# min-power network delivers almost nothing; about 10 dB is where they deliver most of them.
DEFAULT_MIN_SINR_DB = 10.0


class UsageError(ValueError):
    """A bad command-line value: the message names the option and lists the allowed values."""


def scenario_names() -> tuple[str, ...]:
    return swarm_env.scenarios.names()


def controller_names() -> tuple[str, ...]:
    return controllers.policy_names()


def resolve_scenario(name: str) -> Scenario:
    """A registered scenario, or ``swarm<N>`` built by `swarm_env.scenarios.swarm(N)`."""
    if name in swarm_env.scenarios.names():
        return swarm_env.scenarios.get(name)
    match = GENERATED_SWARM.match(name)
    if match:
        return swarm_env.scenarios.swarm(int(match.group(1)))
    raise UsageError(f"scenario: got {name!r}; allowed: {', '.join(scenario_names())} or swarm<N> (N >= 2)")


def file_digest(path: str) -> str:
    """sha1 of a file's bytes (a model file named in a run: retraining it changes the run's key)."""
    digest = hashlib.sha1()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()[:16]


def check_choice(option: str, values: list[str] | tuple[str, ...], allowed: tuple[str, ...],
                 extra: str = "") -> None:
    bad = [v for v in values if v not in allowed]
    if bad:
        raise UsageError(f"{option}: got {', '.join(map(repr, bad))}; allowed: {', '.join(allowed)}{extra}")


def check_scenarios(names: list[str]) -> None:
    bad = [n for n in names if n not in scenario_names() and not (GENERATED_SWARM.match(n) and
                                                                   int(GENERATED_SWARM.match(n).group(1)) >= 2)]
    if bad:
        files = any(n.lower().endswith((".yaml", ".yml", ".json")) for n in bad)
        raise UsageError(f"--scenarios: got {', '.join(map(repr, bad))}; allowed: {', '.join(scenario_names())} "
                         f"or swarm<N> (N >= 2)" + ("; sweeps take no scenario files (run one with python -m "
                                                     "swarm_env --scenario FILE)" if files else ""))


def check_objectives(option: str, names: list[str]) -> None:
    check_choice(option, names, OBJECTIVES)


def check_physics(name: str) -> None:
    check_choice("--physics", [name], PHYSICS)


def check_layers(layers: list[str] | tuple[str, ...]) -> None:
    check_choice("--layers", list(layers), LAYERS)


@dataclass(frozen=True)
class RunSpec:
    """One episode: ``controller`` on ``scenario`` with ``seed`` for ``periods`` control periods.

    ``layers`` is the directive's layer set for the schemes that compile one (SwarmControl);
    empty means the default of `experiments.episode.default_layers`. ``stop_session``/``stop_s``
    stop one session at a time (Fig. 8); ``switch_objective``/``switch_s`` re-program the network
    live. ``max_seconds`` stops the run after the step that exceeds it (scaling studies).
    ``window`` is the number of final periods the summary metrics average over.
    """

    study: str
    scenario: str
    controller: str
    seed: int
    periods: int
    physics: str = "kinematic"
    objective: str = "max_log_rate"
    layers: tuple[str, ...] = ()
    min_sinr_db: float = DEFAULT_MIN_SINR_DB
    stop_session: int | None = None
    stop_s: float | None = None
    switch_objective: str | None = None
    switch_s: float | None = None
    model: str | None = None
    model_digest: str | None = None  # sha1 of the model file: a retrained model is a new run
    message_size: int | None = None
    window: int = 20
    max_seconds: float | None = None
    detail: bool = False
    extra: tuple[tuple[str, Any], ...] = field(default=())

    def params(self) -> dict[str, Any]:
        out = asdict(self)
        out["layers"] = list(self.layers)
        out["extra"] = [list(kv) for kv in self.extra]
        return out

    @property
    def params_hash(self) -> str:
        text = json.dumps(self.params(), sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:10]

    @property
    def key(self) -> str:
        """File-safe id: study, scenario, controller, seed and the hash of every parameter."""
        return f"{self.study}__{self.scenario}__{self.controller}__seed{self.seed}__{self.params_hash}"

    @property
    def label(self) -> str:
        """The name a table or legend shows: the controller, and the objective where it is not the default."""
        if self.objective != "max_log_rate" or self.switch_objective:
            tail = f"→{self.switch_objective}" if self.switch_objective else ""
            return f"{self.controller} ({self.objective}{tail})"
        return self.controller
