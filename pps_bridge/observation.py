"""Building a policy's observation on a drone from the register plane, in the environment's exact form.

`build_observation` assembles the `swarm_env` Dict observation (``L0_motion``, ``L1_physical``,
``L3_network``, ``L4_transport``, ``messages``; see `swarm_env.environment.spaces`) from LUT_L0
(the vehicle's telemetry), LUT_L1/L3/L4 (the radio's measurement) and the peer inbox, with each
field cast to its space's dtype and shape. `PeerInbox` keeps the newest message from each neighbor
and its age in control periods, with the environment's delivery rule: a message sent in period k
counts from period k + 1 on, if its sender was in radio range.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from pps_bridge.peer import PeerMessage
from pps_bridge.register import RegisterPlane

L0_KEYS = ("position_m", "velocity_mps", "battery_fraction", "hold")
RADIO_TABLES = {"L1_physical": "LUT_L1", "L3_network": "LUT_L3", "L4_transport": "LUT_L4"}


class PeerInbox:
    """The newest message from each sender, delivered per the environment's rule."""

    def __init__(self, num_nodes: int, message_size: int) -> None:
        self.values = np.zeros((num_nodes, message_size), dtype=np.float32)
        self.valid = np.zeros(num_nodes, dtype=bool)
        self.sent_period = np.full(num_nodes, -1, dtype=np.int64)
        self.pending: list[PeerMessage] = []
        self.wrong_size = 0
        self.out_of_range = 0

    def offer(self, message: PeerMessage) -> None:
        if message.values.shape != (self.values.shape[1],):
            self.wrong_size += 1
            return
        self.pending.append(message)

    def deliver(self, period: int, hears: dict[int, bool]) -> None:
        """Take every pending message sent before ``period`` whose sender we hear (``hears[j]``)."""
        keep = []
        for m in self.pending:
            if m.period >= period:
                keep.append(m)
                continue
            if not hears.get(m.sender, False):
                self.out_of_range += 1
                continue
            if m.period >= self.sent_period[m.sender]:
                self.values[m.sender] = m.values
                self.valid[m.sender] = True
                self.sent_period[m.sender] = m.period
        self.pending = keep

    def view(self, period: int, slots: np.ndarray) -> dict[str, np.ndarray]:
        n = len(self.valid)
        ok = (slots >= 0) & (slots < n)
        idx = np.where(ok, slots, 0)
        valid = self.valid[idx] & ok
        return {
            "values": np.where(valid[:, None], self.values[idx], 0.0).astype(np.float32),
            "valid": valid.astype(np.int8),
            "age_steps": np.where(valid, period - self.sent_period[idx], -1).astype(np.float32),
        }


def _cast(space: spaces.Space, value: Any) -> Any:
    if isinstance(space, spaces.Dict):
        return {k: _cast(sub, value[k]) for k, sub in space.spaces.items()}
    arr = np.asarray(value, dtype=space.dtype).reshape(space.shape)
    if isinstance(space, spaces.Box):
        arr = np.clip(arr, space.low, space.high).astype(space.dtype)
    return arr


def build_observation(space: spaces.Dict, register: RegisterPlane, inbox: PeerInbox, period: int,
                      hold: bool, round_period: int | None = None) -> dict[str, Any]:
    """The node's observation for ``period`` (raises `StaleEntryError` if a table lacks a key).

    ``round_period``: take the motion state from the end-of-period sample of that period (LUT_L0
    ``round_position_m``/``round_velocity_mps``, the positions the radio measured) where there is one,
    else the newest telemetry."""
    l0 = register["LUT_L0"]
    prefix = ""
    if round_period is not None and l0.get("round_period", default=None) == round_period:
        prefix = "round_"
    raw: dict[str, Any] = {"L0_motion": {
        "position_m": l0.get(prefix + "position_m"),
        "velocity_mps": l0.get(prefix + "velocity_mps"),
        "battery_fraction": [l0.get("battery_fraction", default=1.0)],
        "hold": [1.0 if hold else 0.0],
    }}
    for view, table in RADIO_TABLES.items():
        t = register[table]
        raw[view] = {k: t.get(k) for k in space[view].spaces}
    slots = np.asarray(raw["L3_network"]["neighbor_id"], dtype=np.int64)
    raw["messages"] = inbox.view(period, slots)
    return _cast(space, raw)
