"""Checking agents' actions and gathering them into the world's command arrays.

Rule for bounded boxes (documented in the README): a finite value outside a ``Box`` is clipped into
it when ``action_out_of_bounds="clip"`` (the default, so Gaussian RL policies work), and rejected
when it is ``"raise"``. NaN or infinite values, wrong shapes, missing or unknown keys and discrete
values out of range are always rejected with an `ActionError` naming the agent and the field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from swarm_env.errors import ActionError, field_error

MOTION_HOVER, MOTION_VELOCITY, MOTION_POSITION = 0, 1, 2


@dataclass(frozen=True)
class Commands:
    """All agents' actions as arrays indexed by node (N) and session (S)."""

    motion_mode: np.ndarray  # (N,) int
    velocity_mps: np.ndarray  # (N, 3)
    position_m: np.ndarray  # (N, 3)
    tx_power_dbm: np.ndarray  # (N,)
    next_hop: np.ndarray  # (S, N) int, -1 = none
    set_rate: np.ndarray  # (S,) bool: the session's source sets its rate
    source_rate_bps: np.ndarray  # (S,)
    messages: np.ndarray  # (N, M) float32
    # (N,) int sub-band a controller asks for (MAC layer opted in), -1 = the channel plan's rule
    sub_band: np.ndarray | None = None


def check_value(space: spaces.Space, value: Any, path: str, rule: str) -> Any:
    """Return ``value`` as an array of the space's dtype, clipped or rejected per ``rule``."""
    if isinstance(space, spaces.Dict):
        if not isinstance(value, Mapping):
            raise field_error(path, type(value).__name__, f"a mapping with keys {list(space.spaces)}", ActionError)
        missing = [k for k in space.spaces if k not in value]
        if missing:
            raise field_error(f"{path}.{missing[0]}", "<missing>", f"a value; required keys: {list(space.spaces)}",
                              ActionError)
        unknown = [k for k in value if k not in space.spaces]
        if unknown:
            raise field_error(f"{path}.{unknown[0]}", value[unknown[0]], f"one of the keys {list(space.spaces)}",
                              ActionError)
        return {k: check_value(sub, value[k], f"{path}.{k}", rule) for k, sub in space.spaces.items()}
    if isinstance(space, spaces.Discrete):
        arr = np.asarray(value)
        if arr.size != 1 or not np.all(np.isfinite(arr.astype(float))) or float(arr) != int(float(arr)):
            raise field_error(path, value, f"an integer in [{space.start}, {space.start + space.n - 1}]", ActionError)
        v = int(float(arr))
        if not space.start <= v < space.start + space.n:
            raise field_error(path, v, f"an integer in [{space.start}, {space.start + space.n - 1}]", ActionError)
        return v
    arr = np.asarray(value, dtype=float)
    if arr.shape != space.shape:
        raise field_error(path, f"array of shape {arr.shape}", f"an array of shape {space.shape}", ActionError)
    if not np.isfinite(arr).all():
        raise field_error(path, arr.tolist(), "finite numbers (no NaN or infinity)", ActionError)
    if isinstance(space, spaces.Box):
        low, high = space.low.astype(float), space.high.astype(float)
        if (arr < low).any() or (arr > high).any():
            if rule == "raise":
                raise field_error(path, arr.tolist(), f"values in [{low.tolist()}, {high.tolist()}]", ActionError)
            arr = np.clip(arr, low, high)
        return arr.astype(space.dtype)
    if isinstance(space, spaces.MultiDiscrete):
        if (arr != np.round(arr)).any() or (arr < 0).any() or (arr >= space.nvec).any():
            raise field_error(path, arr.tolist(), f"integers in [0, {(space.nvec - 1).tolist()}]", ActionError)
        return arr.astype(np.int64)
    if isinstance(space, spaces.MultiBinary):
        if ((arr != 0) & (arr != 1)).any():
            raise field_error(path, arr.tolist(), "values 0 or 1", ActionError)
        return arr.astype(np.int8)
    raise ActionError(f"{path}: unsupported space {space}")  # pragma: no cover - spaces are ours


def stacked_box_bounds(action_spaces: Mapping[str, spaces.Dict], agents: list[str]) -> dict[str, tuple]:
    """For every Box field, the agents' float64 bounds stacked to (N, ...): computed once per env."""
    first = action_spaces[agents[0]]
    return {
        key: (np.stack([action_spaces[a][key].low for a in agents]).astype(float),
              np.stack([action_spaces[a][key].high for a in agents]).astype(float))
        for key, sub in first.spaces.items() if isinstance(sub, spaces.Box)
    }


def _field_ok(sub: spaces.Space, stacked: np.ndarray, low: np.ndarray | None, high: np.ndarray | None,
              rule: str) -> np.ndarray:
    """(N,) bool: which agents' values of one field pass the checks that would make check_value raise."""
    n = stacked.shape[0]
    flat = stacked.reshape(n, -1)
    ok = np.isfinite(flat).all(axis=1)
    if isinstance(sub, spaces.Box):
        if rule == "raise":
            ok &= ((flat >= low.reshape(n, -1)) & (flat <= high.reshape(n, -1))).all(axis=1)
    elif isinstance(sub, spaces.Discrete):
        ok &= (flat == np.round(flat)).all(axis=1) & (flat >= sub.start).all(axis=1) & (flat < sub.start + sub.n).all(1)
    elif isinstance(sub, spaces.MultiDiscrete):
        ok &= (flat == np.round(flat)).all(axis=1) & (flat >= 0).all(axis=1) & (flat < sub.nvec.ravel()).all(axis=1)
    elif isinstance(sub, spaces.MultiBinary):
        ok &= ((flat == 0) | (flat == 1)).all(axis=1)
    return ok


def gather_commands(
    actions: Mapping[str, Any],
    agents: list[str],
    action_spaces: Mapping[str, spaces.Dict],
    source_index: np.ndarray,
    rule: str,
    bounds: dict[str, tuple] | None = None,
    required: list[str] | None = None,
) -> Commands:
    """Validate every agent's action and stack them into `Commands` (one row per agent of ``agents``).

    ``required`` (default: all of ``agents``) are the agents that must have sent an action.

    The checks run on each field stacked over all agents; where one fails, `check_value` on that
    agent's action produces the error, so the messages are the same as for a single agent.
    """
    if not isinstance(actions, Mapping):
        raise field_error("actions", type(actions).__name__, "a mapping agent -> action", ActionError)
    required = agents if required is None else required
    agent_set = set(agents)
    unknown = [a for a in actions if a not in agent_set]
    if unknown:
        raise field_error("actions", unknown[0], f"live agents {required}", ActionError)
    missing = [a for a in required if a not in actions]
    if missing:
        raise field_error(f"actions[{missing[0]!r}]", "<missing>", "an action for every live agent", ActionError)
    first = action_spaces[agents[0]]
    keys = set(first.spaces)
    for a in agents:
        value = actions[a]
        if not isinstance(value, Mapping) or set(value) != keys:
            check_value(action_spaces[a], value, f"actions[{a!r}]", rule)  # raises the precise error
    bounds = bounds if bounds is not None else stacked_box_bounds(action_spaces, agents)
    fields: dict[str, np.ndarray] = {}
    for key, sub in first.spaces.items():
        try:
            stacked = np.asarray([actions[a][key] for a in agents], dtype=float)
        except (TypeError, ValueError):
            stacked = None
        if stacked is None or stacked.shape[1:] != sub.shape:
            bad = range(len(agents))
        else:
            low, high = bounds.get(key, (None, None))
            bad = np.flatnonzero(~_field_ok(sub, stacked, low, high, rule))
        for i in bad:
            a = agents[i]
            check_value(action_spaces[a][key], actions[a][key], f"actions[{a!r}].{key}", rule)
        if isinstance(sub, spaces.Box):
            low, high = bounds[key]
            stacked = np.clip(stacked, low, high)
        fields[key] = stacked
    n = len(agents)
    # the stacked fields, row i = agent i; N means "none" and naming oneself is in the space too and
    # means the same
    next_hop = fields["next_hop"].T  # (S, N)
    next_hop = np.where((next_hop >= n) | (next_hop == np.arange(n)[None, :]), -1, next_hop)
    sessions = np.arange(len(source_index))
    source_index = np.asarray(source_index, dtype=np.int64)
    return Commands(
        motion_mode=fields["motion_mode"].astype(np.int64).reshape(n),
        velocity_mps=fields["velocity_mps"].astype(float),
        position_m=fields["position_m"].astype(float),
        tx_power_dbm=fields["tx_power_dbm"][:, 0].astype(float),
        next_hop=next_hop.astype(np.int64),
        set_rate=fields["set_rate"][source_index, sessions].astype(bool),
        source_rate_bps=fields["source_rate_bps"][source_index, sessions].astype(float),
        messages=fields["message"].astype(np.float32),
        sub_band=_requested_bands(fields, first),
    )


def _requested_bands(fields: Mapping[str, np.ndarray], space: spaces.Dict) -> np.ndarray | None:
    """(N,) the sub-band each node asks for, −1 where it leaves the plan's rule (value K); None when
    the action space has no ``sub_band``."""
    if "sub_band" not in space.spaces:
        return None
    rule = space["sub_band"].n - 1
    band = np.asarray(fields["sub_band"], dtype=np.int64).reshape(-1)
    return np.where(band >= rule, -1, band)
