"""Input checks shared by the network modules: each failure names the field and what it may hold."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import SwarmEnvError, field_error


def node_indices(
    values: ArrayLike,
    num_nodes: int,
    field: str,
    cls: type[SwarmEnvError] = SwarmEnvError,
) -> np.ndarray:
    """A 1-D int64 copy of ``values``; every entry must be a node index in 0..num_nodes-1."""
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise field_error(f"{field}.shape", arr.shape, "a 1-D array of node indices", cls)
    arr = integral_array(arr, field, cls)
    bad = np.flatnonzero((arr < 0) | (arr >= num_nodes))
    if bad.size:
        j = int(bad[0])
        raise field_error(f"{field}[{j}]", int(arr[j]), f"a node index in 0..{num_nodes - 1}", cls)
    return arr


def integral_array(arr: np.ndarray, field: str, cls: type[SwarmEnvError]) -> np.ndarray:
    """Integers, or floats that hold whole numbers (as action spaces may deliver them), as int64."""
    numeric = np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    if arr.dtype == bool or not numeric:
        raise field_error(f"{field}.dtype", str(arr.dtype), "an integer array", cls)
    if np.issubdtype(arr.dtype, np.floating):
        bad = ~np.isfinite(arr) | (arr != np.round(arr))
        if bad.any():
            where = tuple(int(v) for v in np.argwhere(bad)[0])
            raise field_error(_entry(field, where), float(arr[where]), "whole numbers", cls)
    return arr.astype(np.int64)


def nonnegative_array(
    values: ArrayLike,
    shape: tuple[int, ...],
    field: str,
    *,
    allow_inf: bool = False,
    cls: type[SwarmEnvError] = SwarmEnvError,
    copy: bool = True,
) -> np.ndarray:
    """A float64 copy of ``values`` broadcast to ``shape``; entries finite (or +inf) and >= 0.

    ``copy=False``: a read-only broadcast view instead, for inputs that are only read.
    """
    arr = np.asarray(values, dtype=float)
    try:
        view = np.broadcast_to(arr, shape)
    except ValueError:
        raise field_error(f"{field}.shape", arr.shape, f"{shape} or broadcastable to it", cls) from None
    # min >= 0 fails on NaN and on negative numbers, max < inf on infinities: two reductions, no
    # temporaries; the first bad entry is looked for only when there is one
    if arr.size and not (arr.min() >= 0 and (allow_inf or arr.max() < np.inf)):
        ok = (view >= 0) & (np.isfinite(view) | (allow_inf & np.isposinf(view)))
        where = tuple(int(v) for v in np.argwhere(~ok)[0])
        allowed = "a number >= 0 (inf allowed)" if allow_inf else "a finite number >= 0"
        raise field_error(_entry(field, where), float(view[where]), allowed, cls)
    return view.copy() if copy else view


def square_matrix(values: ArrayLike, field: str, cls: type[SwarmEnvError] = SwarmEnvError,
                  *, copy: bool = True) -> np.ndarray:
    """A float64 (N, N) copy of ``values`` (``copy=False``: ``values`` itself where it is float64)."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise field_error(f"{field}.shape", arr.shape, "a square (N, N) matrix", cls)
    return arr.copy() if copy else arr


def _entry(field: str, where: tuple[int, ...]) -> str:
    return f"{field}[{', '.join(str(w) for w in where)}]" if where else field


__all__ = ["integral_array", "node_indices", "nonnegative_array", "square_matrix"]
