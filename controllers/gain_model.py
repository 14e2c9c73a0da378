"""A log-distance gain model fitted to the link-state table, to predict gains at relay layouts not flown yet.

The cross-layer plan (`controllers.cross_layer_plan`) may fly the free relays to another layout.
Gains there are not measured, so the plan predicts them with the model every radio textbook starts
from, G_dB = a − 10·η·log10(max(d, d0)/d0), fitted by least squares to every gain the table holds
against the distance between the positions the rows report (d0: the radio's reference distance,
a mission parameter). Each pair keeps its own residual (what shadowing or an obstacle did to it at
the measured positions) where neither end moves; a pair with a moved end gets the fitted mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_PAIRS = 3  # fewer measured pairs than this: no fit


@dataclass(frozen=True)
class LogDistanceFit:
    intercept_db: float  # a: the gain at the reference distance
    exponent: float  # η
    reference_distance_m: float

    def gain_db(self, distance_m: np.ndarray) -> np.ndarray:
        d = np.maximum(np.asarray(distance_m, dtype=float), self.reference_distance_m) / self.reference_distance_m
        return self.intercept_db - 10.0 * self.exponent * np.log10(d)


def _distances(positions_m: np.ndarray) -> np.ndarray:
    pos = np.asarray(positions_m, dtype=float)
    return np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)


def fit_log_distance(gain: np.ndarray, positions_m: np.ndarray, reference_distance_m: float) -> LogDistanceFit | None:
    """Least-squares (a, η) over the pairs with a measured gain and known positions; None with fewer
    than ``MIN_PAIRS`` such pairs or no spread in distance."""
    pos = np.asarray(positions_m, dtype=float)
    g = np.asarray(gain, dtype=float)
    known = (g > 0.0) & np.all(np.isfinite(pos), axis=1)[:, None] & np.all(np.isfinite(pos), axis=1)[None, :]
    np.fill_diagonal(known, False)
    if int(known.sum()) < MIN_PAIRS:
        return None
    d0 = float(reference_distance_m)
    x = -10.0 * np.log10(np.maximum(_distances(np.nan_to_num(pos)), d0) / d0)[known]
    y = 10.0 * np.log10(g[known])
    if np.ptp(x) <= 1e-9:
        return None
    exponent, intercept = np.polyfit(x, y, 1)
    return LogDistanceFit(intercept_db=float(intercept), exponent=float(exponent), reference_distance_m=d0)


def predict_gain(fit: LogDistanceFit, gain: np.ndarray, measured_at_m: np.ndarray, layout_m: np.ndarray,
                 moved: np.ndarray) -> np.ndarray:
    """(N, N) predicted gains with the nodes at ``layout_m``: the fitted mean plus each pair's measured
    residual where neither end moved (``moved``: (N,) bool), the fitted mean alone otherwise."""
    g = np.asarray(gain, dtype=float)
    mean_then = fit.gain_db(_distances(np.nan_to_num(np.asarray(measured_at_m, dtype=float))))
    mean_now = fit.gain_db(_distances(np.asarray(layout_m, dtype=float)))
    with np.errstate(divide="ignore"):
        residual = np.where(g > 0.0, 10.0 * np.log10(np.where(g > 0.0, g, 1.0)) - mean_then, 0.0)
    moved = np.asarray(moved, dtype=bool)
    keep = ~(moved[:, None] | moved[None, :])
    out = 10.0 ** ((mean_now + np.where(keep, residual, 0.0)) / 10.0)
    out[keep & (g <= 0.0)] = 0.0  # a pair that did not hear each other and did not move still does not
    np.fill_diagonal(out, 0.0)
    return out


__all__ = ["LogDistanceFit", "fit_log_distance", "predict_gain"]
