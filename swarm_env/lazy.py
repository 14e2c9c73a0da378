"""Submodules reachable as attributes without importing them up front (PEP 562).

``import swarm_env; swarm_env.wrappers`` has to work as the README shows it, yet importing every
subpackage eagerly would load pybullet, matplotlib and the controllers for a one-line script. A
package calls `lazy_submodules` once and gets a module ``__getattr__`` that imports a submodule
on first access, and a ``__dir__`` that lists them (for tab completion).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable, Mapping
from types import ModuleType
from typing import Any


def lazy_submodules(package: str, path: Iterable[str], namespace: Mapping[str, Any]
                    ) -> tuple[Callable[[str], ModuleType], Callable[[], list[str]]]:
    """(``__getattr__``, ``__dir__``) for ``package`` (its ``__name__``, ``__path__`` and ``globals()``).

    Private names (``_x``, ``__main__``) are left out: importing ``__main__`` would run a command.
    """
    names = frozenset(m.name for m in pkgutil.iter_modules(list(path)) if not m.name.startswith("_"))

    def __getattr__(name: str) -> ModuleType:  # noqa: N807  (the name PEP 562 looks up)
        if name in names:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(namespace) | names)

    return __getattr__, __dir__
