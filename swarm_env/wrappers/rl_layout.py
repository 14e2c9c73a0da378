"""The slot layout of the RL view (`swarm_env.wrappers.rl`): what every index of its vectors means.

A layout depends only on the slot counts (K neighbours, S sessions), the message size M and whether
the scenario has a ``sub_band`` action, never on the number of nodes or sessions of the scenario, so
a policy built for one layout runs on every scenario with the same layout. `check_compatible` says,
with one error naming the field, why two layouts differ (a model saved with ``layout.to_dict()``
against the env it is asked to run in).

Observation (one float32 vector; blocks in this order, each feature's width in brackets):

* own state: ``tx_power_rel_db`` [1] (p − p_max)/10 dB; ``interference_over_noise_db`` [1]
  (I − N)/20 dB; ``position`` [3] relative to the room's centre over its half extent;
  ``velocity`` [3] over the maximum speed; ``battery`` [1]; ``movable`` [1]; ``role`` [4] one-hot
  source/relay/destination/ground; ``sub_band`` [1] the radio's sub-band / the number of sub-bands.
* K neighbour slots, strongest received gain first: ``present`` [1]; ``in_range`` [1];
  ``rel_position`` [3] neighbour minus own over the room's largest extent and ``distance`` [1]
  (zeros out of radio range, where no beacon is decoded); ``full_power_snr_db`` [1] the
  neighbour's SNR at this node's maximum power, gain + p_max − noise, /20 dB; ``sinr_in_db`` [1] and
  ``sinr_out_db`` [1] /20 dB; ``message_valid`` [1]; ``message_age`` [1] ln(1 + age in steps);
  ``next_hop_of`` [S] 1 where this neighbour is the node's next hop for session slot j;
  ``message`` [M] the neighbour's newest message as it was sent (a unit message arrives as 1).
* S session slots: ``present``, ``active``, ``is_source``, ``is_destination``, ``forwards`` (the node
  is on the session's route from its source, destination excluded: the sessions whose next hop it
  may change), ``hop_index`` (position on the route / 4, −0.25 off it), ``has_route`` (the node's
  next hops reach the destination), ``hops_to_destination`` (/ 4, 0 without a route),
  ``has_next_hop``, ``next_hop_sinr_db`` (SINR to the current next hop / 20 dB, 0 when that node is
  not in a slot), log rates ``source_rate``, ``throughput``, ``forwarded``, ``dropped``
  (1 + ln(r / R_b)/10, floored at 0, so 0 is no traffic and 1 the raw bit rate R_b),
  ``queue_packets`` ln(1 + queue in packets) and ``min_rate`` (the session's minimum rate, log
  scaled like the rates) [1 each].

Every feature is clipped to [−10, 10]; an empty slot is all zeros (its ``present`` flag 0).

Action (a Dict of two flat vectors, the same for every agent):

* ``continuous``: Box(−1, 1) of size 1 + S + 3 + M: ``power_step`` [1] (× ``power_step_db``, added
  to the current power in dB), ``rate_step`` [S] (the session's source rate times
  2^(u · ``rate_step_octaves``); exactly 0 leaves it to AIMD, as the Dict env's keep action does),
  ``velocity`` [3] (× the maximum speed; all zero = hover) and ``message`` [M] (sent as it is).
* ``discrete``: MultiDiscrete of S entries with K + 1 choices each (``next_hop``: neighbour slot
  0 … K−1, K = keep), then, in scenarios whose Dict env has ``sub_band``, one entry with Kb + 1
  choices (sub-band 0 … Kb−1, Kb = keep).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from swarm_env.errors import LayoutError, field_error

LAYOUT_VERSION = "rl-v1"

OWN_FEATURES: tuple[tuple[str, int], ...] = (
    ("tx_power_rel_db", 1), ("interference_over_noise_db", 1), ("position", 3), ("velocity", 3),
    ("battery", 1), ("movable", 1), ("role", 4), ("sub_band", 1),
)
SESSION_FEATURES: tuple[tuple[str, int], ...] = (
    ("present", 1), ("active", 1), ("is_source", 1), ("is_destination", 1), ("forwards", 1), ("hop_index", 1),
    ("has_route", 1), ("hops_to_destination", 1), ("has_next_hop", 1), ("next_hop_sinr_db", 1),
    ("source_rate", 1), ("throughput", 1), ("forwarded", 1), ("dropped", 1), ("queue_packets", 1),
    ("min_rate", 1),
)


def neighbor_features(session_slots: int, message_size: int) -> tuple[tuple[str, int], ...]:
    return (
        ("present", 1), ("in_range", 1), ("rel_position", 3), ("distance", 1), ("full_power_snr_db", 1),
        ("sinr_in_db", 1), ("sinr_out_db", 1), ("message_valid", 1), ("message_age", 1),
        ("next_hop_of", session_slots), ("message", message_size),
    )


def _width(features: tuple[tuple[str, int], ...]) -> int:
    return sum(size for _, size in features)


@dataclass(frozen=True)
class RLLayout:
    """Slot counts and sizes of the RL view; equal layouts mean interchangeable policies."""

    neighbor_slots: int
    session_slots: int
    message_size: int
    sub_band_choices: int  # Kb + 1 where the action has a sub-band entry, else 0
    version: str = LAYOUT_VERSION

    # --- feature blocks ----------------------------------------------------------------------
    @property
    def own_features(self) -> tuple[tuple[str, int], ...]:
        return OWN_FEATURES

    @property
    def neighbor_features(self) -> tuple[tuple[str, int], ...]:
        return neighbor_features(self.session_slots, self.message_size)

    @property
    def session_features(self) -> tuple[tuple[str, int], ...]:
        return SESSION_FEATURES

    @property
    def own_size(self) -> int:
        return _width(OWN_FEATURES)

    @property
    def neighbor_size(self) -> int:
        return _width(self.neighbor_features)

    @property
    def session_size(self) -> int:
        return _width(SESSION_FEATURES)

    @property
    def observation_size(self) -> int:
        return self.own_size + self.neighbor_slots * self.neighbor_size + self.session_slots * self.session_size

    def observation_slices(self) -> dict[str, slice]:
        """Every feature's indices in the observation vector: ``own.position``, ``neighbors[2].message``,
        ``sessions[0].queue_packets``."""
        out: dict[str, slice] = {}
        start = 0
        blocks = [("own", OWN_FEATURES)]
        blocks += [(f"neighbors[{k}]", self.neighbor_features) for k in range(self.neighbor_slots)]
        blocks += [(f"sessions[{j}]", SESSION_FEATURES) for j in range(self.session_slots)]
        for prefix, features in blocks:
            for name, size in features:
                out[f"{prefix}.{name}"] = slice(start, start + size)
                start += size
        return out

    # --- actions -----------------------------------------------------------------------------
    @property
    def continuous_fields(self) -> tuple[tuple[str, int], ...]:
        return (("power_step", 1), ("rate_step", self.session_slots), ("velocity", 3), ("message", self.message_size))

    @property
    def continuous_size(self) -> int:
        return _width(self.continuous_fields)

    def continuous_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.continuous_fields:
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def discrete_nvec(self) -> tuple[int, ...]:
        hops = (self.neighbor_slots + 1,) * self.session_slots
        return hops + ((self.sub_band_choices,) if self.sub_band_choices else ())

    @property
    def keep_hop(self) -> int:
        """The ``next_hop`` choice that keeps the current next hop (K)."""
        return self.neighbor_slots

    # --- persistence ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RLLayout:
        if not isinstance(data, Mapping):
            raise field_error("layout", type(data).__name__, "a mapping from RLLayout.to_dict()", LayoutError)
        known = [f for f in cls.__dataclass_fields__]
        for key in data:
            if key not in known:
                raise field_error(f"layout.{key}", data[key], f"one of the keys {known}", LayoutError)
        for key in ("neighbor_slots", "session_slots", "message_size", "sub_band_choices"):
            if key not in data:
                raise field_error(f"layout.{key}", "<missing>", "an integer", LayoutError)
            value = data[key]
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise field_error(f"layout.{key}", value, "an integer >= 0", LayoutError)
        return cls(**dict(data))


def _as_layout(value: RLLayout | Mapping[str, Any], name: str) -> RLLayout:
    if isinstance(value, RLLayout):
        return value
    if isinstance(value, Mapping):
        return RLLayout.from_dict(value)
    raise field_error(name, type(value).__name__, "an RLLayout or its to_dict()", LayoutError)


def check_compatible(expected: RLLayout | Mapping[str, Any], actual: RLLayout | Mapping[str, Any]) -> None:
    """Raise `LayoutError` naming the first field where ``actual`` (e.g. the env's ``env.layout``)
    differs from ``expected`` (e.g. the layout a model was trained with); return None when they fit."""
    a, b = _as_layout(expected, "expected layout"), _as_layout(actual, "actual layout")
    hints = {
        "version": "the RL view's feature set changed: retrain or use the matching version",
        "neighbor_slots": "set rl_env(..., neighbor_slots=) to the model's",
        "session_slots": "set rl_env(..., session_slots=) to the model's",
        "message_size": "set rl_env(..., message_size=) to the model's",
        "sub_band_choices": "the model was built for a scenario with another sub-band action "
                            "(0 = none: random access; Kb + 1 in the FDM world)",
    }
    for name, hint in hints.items():
        want, got = getattr(a, name), getattr(b, name)
        if want != got:
            raise LayoutError(f"layout.{name}: got {got!r}; allowed: {want!r} ({hint})", field=f"layout.{name}")
