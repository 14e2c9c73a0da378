"""The RL view's actions of every agent of B worlds, turned into the worlds' commands.

This is `swarm_env.wrappers.rl.RLParallelEnv.dict_action` followed by the Dict env's
`gather_commands`, as arrays over (world, agent): start from the Dict env's keep action (hover, same
power, same next hops, AIMD rates, the sub-band asked before, a zero message), apply the requested
power and rate steps, velocity, message, masked next-hop choices and sub-band, then clip every Box
field to the Dict action space and map "none" next hops to −1. A failed node's action is its keep
action, as the Dict env rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_env.batched.commands import BatchedCommands
from swarm_env.environment.actions import MOTION_HOVER, MOTION_VELOCITY
from swarm_env.errors import ActionError, field_error
from swarm_env.wrappers.rl import REASONS, outgoing_message
from swarm_env.wrappers.rl_encode import EncodedObservations


@dataclass(frozen=True)
class RLActionRules:
    """The fixed facts the decoding needs (taken from one single RL env of the scenario)."""

    num_nodes: int
    num_sessions: int
    neighbor_slots: int
    session_slots: int
    continuous_slices: dict[str, slice]
    discrete_nvec: np.ndarray
    band_keep: int | None  # the sub-band entry's "keep" choice (None: no sub-band action)
    sources: np.ndarray
    p_min_dbm: np.ndarray
    p_max_dbm: np.ndarray
    min_rate_bps: np.ndarray
    max_rate_bps: np.ndarray
    max_speed_mps: float
    power_step_db: float
    rate_step_octaves: float
    messages: str
    mask_violation: str
    out_of_bounds: str
    bounds: dict[str, tuple[np.ndarray, np.ndarray]]  # the Dict action space's Box bounds, (N, ...)
    agents: tuple[str, ...]


def check_continuous(rules: RLActionRules, value: np.ndarray) -> np.ndarray:
    """(B, N, C) floats in [−1, 1]; out-of-range values clipped or refused per the env's rule."""
    arr = np.asarray(value, dtype=float)
    size = rules.continuous_slices["message"].stop
    if arr.ndim != 3 or arr.shape[1:] != (rules.num_nodes, size):
        raise field_error("actions.continuous.shape", arr.shape, f"(worlds, {rules.num_nodes}, {size})", ActionError)
    bad = ~np.isfinite(arr)
    if bad.any():
        w, i, k = (int(v) for v in np.argwhere(bad)[0])
        raise field_error(f"actions[{rules.agents[i]!r}].continuous[world {w}, {k}]", float(arr[w, i, k]),
                          "finite numbers (no NaN or infinity)", ActionError)
    outside = (arr < -1.0) | (arr > 1.0)
    if outside.any():
        if rules.out_of_bounds == "raise":
            w, i, k = (int(v) for v in np.argwhere(outside)[0])
            name = next(f"{key}[{k - sl.start}]" for key, sl in rules.continuous_slices.items()
                        if sl.start <= k < sl.stop)
            raise field_error(f"actions[{rules.agents[i]!r}].continuous[world {w}, {k}] ({name})",
                              float(arr[w, i, k]), "a number in [-1, 1]", ActionError)
        arr = np.clip(arr, -1.0, 1.0)
    return arr


def check_discrete(rules: RLActionRules, value: np.ndarray) -> np.ndarray:
    """(B, N, D) whole numbers inside the MultiDiscrete's choices."""
    arr = np.asarray(value, dtype=float)
    nvec = rules.discrete_nvec
    if arr.ndim != 3 or arr.shape[1:] != (rules.num_nodes, nvec.size):
        raise field_error("actions.discrete.shape", arr.shape, f"(worlds, {rules.num_nodes}, {nvec.size})",
                          ActionError)
    bad = ~np.isfinite(arr) | (arr != np.round(arr)) | (arr < 0) | (arr >= nvec)
    if bad.any():
        w, i, k = (int(v) for v in np.argwhere(bad)[0])
        raise field_error(f"actions[{rules.agents[i]!r}].discrete[world {w}, {k}]", float(arr[w, i, k]),
                          f"integers in [0, {(nvec - 1).tolist()}] (next hop: neighbour slot 0.."
                          f"{rules.neighbor_slots - 1} or {rules.neighbor_slots} = keep)", ActionError)
    return arr.astype(np.int64)


def decode_rl_actions(rules: RLActionRules, continuous: np.ndarray, discrete: np.ndarray,
                      enc: EncodedObservations, tx_power_dbm: np.ndarray, positions_m: np.ndarray,
                      next_hop: np.ndarray, source_rate_bps: np.ndarray, requested_sub_band: np.ndarray,
                      failed: np.ndarray) -> BatchedCommands:
    """The worlds' commands for the agents' RL actions (see the module docstring). ``enc`` is the
    encoding of the observations the actions answer, rows world-major (world·N + node)."""
    cont = check_continuous(rules, continuous)
    disc = check_discrete(rules, discrete)
    b, n = cont.shape[:2]
    s_count = rules.num_sessions
    f32 = np.float32
    c = rules.continuous_slices
    bounds = rules.bounds
    nodes = np.arange(n)
    keep_power = tx_power_dbm.astype(f32)  # (B, N)
    step = cont[..., c["power_step"].start]
    stepped_power = np.clip(keep_power.astype(float) + step * rules.power_step_db, rules.p_min_dbm, rules.p_max_dbm)
    power = np.where((step != 0.0) & ~failed, stepped_power.astype(f32), keep_power)
    lo, hi = bounds["tx_power_dbm"]
    power = np.clip(power.astype(float)[..., None], lo, hi)[..., 0]
    # rates: only the session's source's row is read by gather_commands
    lo, hi = bounds["source_rate_bps"]
    keep_rate = np.clip(source_rate_bps, lo[0], hi[0]).astype(f32)  # (B, S), every agent's keep holds all sessions
    slot_sessions = enc.slot_sessions.reshape(b, n, -1)
    src = rules.sources
    src_slots = slot_sessions[:, src, :]  # (B, S, S_slots): the source's session slots
    is_slot = src_slots == np.arange(s_count)[None, :, None]
    has_slot = is_slot.any(axis=2)
    slot_of = is_slot.argmax(axis=2)  # (B, S)
    rate_steps = cont[..., c["rate_step"]][:, src, :]  # (B, S, S_slots)
    rate_step = np.where(has_slot, np.take_along_axis(rate_steps, slot_of[..., None], axis=2)[..., 0], 0.0)
    stepped = has_slot & (rate_step != 0.0)
    new_rate = np.clip(keep_rate.astype(float) * 2.0 ** (rate_step * rules.rate_step_octaves), rules.min_rate_bps,
                       rules.max_rate_bps).astype(f32)
    rate32 = np.where(stepped, new_rate, keep_rate)
    source_failed = failed[:, src]
    set_rate = stepped & ~source_failed
    rate32 = np.where(source_failed, keep_rate, rate32)
    rate = np.clip(rate32.astype(float), lo[src, np.arange(s_count)], hi[src, np.arange(s_count)])
    # motion: a non-zero velocity flies at it, else hover
    velocity = cont[..., c["velocity"]]
    moving = np.any(velocity != 0.0, axis=2) & ~failed
    mode = np.where(moving, MOTION_VELOCITY, MOTION_HOVER).astype(np.int64)
    lo, hi = bounds["velocity_mps"]
    vel = np.clip(np.where(moving[..., None], (velocity * rules.max_speed_mps).astype(f32), f32(0.0)).astype(float),
                  lo, hi)
    lo, hi = bounds["position_m"]
    position = np.clip(np.clip(positions_m, lo, hi).astype(f32).astype(float), lo, hi)
    lo, hi = bounds["message"]
    message = outgoing_message(cont[..., c["message"]], rules.messages)
    message = np.where(failed[..., None], f32(0.0), message)
    message = np.clip(message.astype(float), lo, hi).astype(f32)
    # next hops: the agent's column of the table, with its allowed slot choices written in
    keep_hop = rules.neighbor_slots
    table = np.swapaxes(np.where(next_hop < 0, n, next_hop), 1, 2).copy()  # (B, N, S)
    mask = enc.mask.reshape(b, n, rules.session_slots, keep_hop + 1)
    slot_nodes = enc.slot_nodes.reshape(b, n, keep_hop)
    worlds, agents = np.meshgrid(np.arange(b), nodes, indexing="ij")
    for j in range(rules.session_slots):
        choice = disc[..., j]
        wants = (choice != keep_hop) & ~failed
        allowed = np.take_along_axis(mask[:, :, j, :], choice[..., None], axis=2)[..., 0] > 0
        if rules.mask_violation == "raise" and (wants & ~allowed).any():
            w, i = (int(v) for v in np.argwhere(wants & ~allowed)[0])
            raise _mask_error(rules, enc, w, i, j, int(choice[w, i]))
        go = wants & allowed
        sessions = slot_sessions[..., j]
        target = np.take_along_axis(slot_nodes, np.minimum(choice, keep_hop - 1)[..., None], axis=2)[..., 0]
        table[worlds[go], agents[go], sessions[go]] = target[go]
    hops = np.swapaxes(table, 1, 2)  # (B, S, N)
    hops = np.where((hops >= n) | (hops == nodes), -1, hops).astype(np.int64)
    sub_band = None
    if rules.band_keep is not None:
        asked = requested_sub_band
        keep_band = np.where((asked >= 0) & (asked < rules.band_keep), asked, rules.band_keep)
        band = np.where((disc[..., rules.session_slots] != rules.band_keep) & ~failed,
                        disc[..., rules.session_slots], keep_band)
        sub_band = np.where(band >= rules.band_keep, -1, band).astype(np.int64)
    return BatchedCommands(
        motion_mode=mode, velocity_mps=vel, position_m=position, tx_power_dbm=power,
        next_hop=hops, set_rate=set_rate, source_rate_bps=rate, messages=message, sub_band=sub_band)


def _mask_error(rules: RLActionRules, enc: EncodedObservations, w: int, i: int, j: int, choice: int) -> ActionError:
    row = w * rules.num_nodes + i
    s = int(enc.slot_sessions[row, j])
    session = f"session {s}" if s >= 0 else "an empty session slot"
    allowed = [str(k) for k in np.flatnonzero(enc.mask[row, j, :-1])]
    keep = rules.neighbor_slots
    reason = REASONS.get(int(enc.reason[row, j, choice]), "ruled out")
    return field_error(
        f"actions[{rules.agents[i]!r}].discrete[world {w}, {j}]", choice,
        f"{', '.join([*allowed, str(keep)])} ({keep} = keep) for the next hop of {session}; "
        f"slot {choice} is {reason} (mask_violation='clip' turns it into keep)", ActionError)
