"""The named experiments. Each module gives ``NAME``, ``TITLE``, ``add_arguments``, ``build_specs``,
``protocol`` and ``report`` (and optionally ``waves``/``prune`` to run in dependent waves).

`STUDIES` imports a study's module on first use, so ``swarmcontrol --help`` lists the studies from
`TITLES` without importing numpy, matplotlib, cvxpy or the controllers (each study module's
``TITLE`` equals its entry here; a test checks it). A study's options (``DEFAULTS``,
``add_arguments``) are defined in the light `options` module, so ``swarmcontrol <study> --help``
imports no study either.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from types import ModuleType

TITLES = {
    "compare": "Scheme comparison (paper Figs. 7 and 12)",
    "switch": "Objective switching and session stop (paper Fig. 8)",
    "relay": "Mixed ground/aerial relay network (paper Fig. 9)",
    "flight": "Chamber flights with trajectories (paper Figs. 10–12)",
    "scale": "Scaling: throughput and controller time versus swarm size",
}


class _LazyStudies(Mapping[str, ModuleType]):
    """name → study module, imported when it is first looked up."""

    def __getitem__(self, name: str) -> ModuleType:
        if name not in TITLES:
            raise KeyError(name)
        return importlib.import_module(f"{__name__}.{name}")

    def __iter__(self) -> Iterator[str]:
        return iter(TITLES)

    def __len__(self) -> int:
        return len(TITLES)


STUDIES: Mapping[str, ModuleType] = _LazyStudies()

__all__ = ["STUDIES", "TITLES"]
