"""No Control (NC): fixed average parameters, nothing adapts.

Every node transmits at a fixed power (by default the middle of its power range in watts, e.g.
5.05 mW = 7.0 dBm for −20…10 dBm; the middle in dB, −5 dBm, leaves every link of the paper's
scenarios below the GMSK cliff, so NC would deliver nothing anywhere), sources send
at a fixed rate (by default a quarter of the GMSK raw bit rate, MATH.md §4), routes stay the
hop-count shortest routes the network formed at start-up (the env's initial next hops), nobody
moves. No messages.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.base import Action, Observation, PolicySpec, hover_action


class NoControl:
    """Fixed power, fixed rate, start-up min-hop routes, hover."""

    def __init__(self, power_dbm: float | None = None, rate_bps: float | None = None) -> None:
        self.power_dbm = power_dbm
        self.rate_bps = rate_bps

    def reset(self, agent: str, spec: PolicySpec) -> None:
        self.spec = spec
        if self.power_dbm is None:  # the middle of the range in watts
            power = 10.0 * math.log10((10.0 ** (spec.p_min_dbm / 10.0) + 10.0 ** (spec.p_max_dbm / 10.0)) / 2.0)
        else:
            power = self.power_dbm
        self._power = np.array([np.clip(power, spec.p_min_dbm, spec.p_max_dbm)], dtype=np.float32)
        rate = spec.channel.raw_bit_rate_bps / 4.0 if self.rate_bps is None else self.rate_bps
        self._rate = np.array([np.clip(rate, s.min_rate_bps, s.max_rate_bps) for s in spec.sessions], dtype=np.float32)
        self._routes: np.ndarray | None = None

    def act(self, observation: Observation) -> Action:
        action = hover_action(self.spec, observation)
        if self._routes is None:  # the routes the network formed at start-up, kept for the episode
            self._routes = np.asarray(observation["L3_network"]["next_hop"], dtype=np.int64).copy()
        action["next_hop"] = self._routes.copy()
        action["tx_power_dbm"] = self._power.copy()
        sourced = np.asarray(observation["L3_network"]["is_source"], dtype=bool)
        action["set_rate"] = sourced.astype(np.int8)
        action["source_rate_bps"] = self._rate.copy()
        return action
