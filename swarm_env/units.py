"""Unit conversions. SI units (W, m, s, Hz) inside the package; dB and dBm only at the edges."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

SPEED_OF_LIGHT_MPS = 299_792_458.0
THERMAL_NOISE_DBM_PER_HZ = -174.0


def db_to_linear(db: ArrayLike) -> np.ndarray:
    return np.power(10.0, np.asarray(db, dtype=float) / 10.0)


def linear_to_db(x: ArrayLike) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(np.asarray(x, dtype=float))


def dbm_to_w(dbm: ArrayLike) -> np.ndarray:
    return np.power(10.0, (np.asarray(dbm, dtype=float) - 30.0) / 10.0)


def w_to_dbm(w: ArrayLike) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(np.asarray(w, dtype=float)) + 30.0
