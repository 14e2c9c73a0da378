"""The paper's experiments and our own: sweeps, tables, plots and the `swarmcontrol` command.

    swarmcontrol                 # compare s1–s6 × 4 schemes × 3 seeds → results/compare/REPORT.md
    swarmcontrol list            # scenarios, controllers, objectives, experiments

Modules: `spec` (what one run is, its resumable key), `episode` (running it in a worker),
`events` (live objective switches, time budgets), `metrics` (trace → summary and per-step rows),
`engines` (local process pool, Ray), `store` (atomic run files, CSV/Parquet tables, manifest),
`stats` (mean ± 95 % t CI), `paper` (the published numbers), `plots`, `report`, `studies` (compare,
switch, relay, flight, scale) and `cli`. `train` and `rl` are the RL trainer's. See docs/experiments.md.
"""

import importlib as _importlib
import pkgutil as _pkgutil
from types import ModuleType as _ModuleType

# Submodules on first access (``experiments.engines``), like swarm_env.lazy.lazy_submodules; kept
# here without importing swarm_env so that ``swarmcontrol --help`` loads nothing heavy.
_SUBMODULES = frozenset(m.name for m in _pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def __getattr__(name: str) -> _ModuleType:
    if name in _SUBMODULES:
        return _importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _SUBMODULES)
