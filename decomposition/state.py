"""What an optimizer knows of the network at one moment, and its active links in matrix form.

Both the centralized reference and the distributed node programs read the network through these two
records, so they optimize exactly the same model: node powers p (W), the links of the sessions'
current routes, SINR_l = g_l·p_tx(l) / (N + Σ_j F_lj·p_j) with the FDM plan of `swarm_env.network`,
and the capacity model c_l = min(W·log2(1 + SINR_l/Γ), R_b) of `swarm_env.radio.capacity`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from swarm_env.network import min_hop_routes, trace_path
from swarm_env.network.channels import scenario_sub_bands
from swarm_env.radio.model import RadioModel
from swarm_env.radio.noise import noise_w
from swarm_env.radio.params import NEIGHBOR_SNR_DB
from swarm_env.radio.range import in_radio_range
from swarm_env.radio.sinr import channel_leakage_matrix
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

# the env's radio range rule: a link exists where the SNR at full power reaches this
RANGE_SNR_DB = NEIGHBOR_SNR_DB


@dataclass(frozen=True)
class NetworkState:
    """Positions, measured gains, noise and routes (node index order of the scenario)."""

    positions_m: np.ndarray  # (N, 3)
    gain: np.ndarray  # (N, N) linear, [i, k] from i to k, diagonal 0
    noise_w: float
    next_hop: np.ndarray  # (S, N), -1 = none
    session_active: np.ndarray  # (S,) bool

    @classmethod
    def from_scenario(cls, scenario: Scenario, *, seed: int = 0, positions_m: np.ndarray | None = None,
                      next_hop: np.ndarray | None = None) -> NetworkState:
        """Gains from the radio model (shadowing drawn with ``seed``), min-hop routes unless given."""
        pos = scenario.initial_positions_m() if positions_m is None else np.asarray(positions_m, dtype=float)
        mins, maxs, loss = scenario.obstacle_arrays()
        model = RadioModel(scenario.channel, mins, maxs, loss)
        try:
            model.reset(scenario.num_nodes, np.random.default_rng(seed))
            gain = np.array(model.gain(pos), dtype=float)
        finally:
            model.close()
        noise = noise_w(scenario.channel)
        if next_hop is None:
            _, p_max = scenario.power_limits_dbm()
            reach = in_radio_range(gain, dbm_to_w(p_max), noise, RANGE_SNR_DB)
            _, dst = scenario.session_endpoints()
            next_hop = min_hop_routes(reach, dst)
        active = np.ones(len(scenario.sessions), dtype=bool)
        return cls(pos, gain, float(noise), np.asarray(next_hop, dtype=np.int64), active)

    @classmethod
    def from_snapshot(cls, snapshot) -> NetworkState:
        """The true state logged by the environment (for measuring a controller's gap)."""
        return cls(np.array(snapshot.positions_m), np.array(snapshot.gain, dtype=float), float(snapshot.noise_w),
                   np.array(snapshot.routes), np.array(snapshot.session_active))


@dataclass(frozen=True)
class LinkSet:
    """The links of the active sessions' routes, with everything the rate and power problems need.

    ``routing[l, s]`` is 1 when session s uses link l. ``cross_gain[l, j]`` is ζ(c_j, c_tx(l))·G[j, rx_l]
    for every node j that transmits on some link and is neither end of l, else 0.
    """

    tx: np.ndarray  # (L,)
    rx: np.ndarray  # (L,)
    routing: np.ndarray  # (L, S) 0/1
    direct_gain: np.ndarray  # (L,)
    cross_gain: np.ndarray  # (L, N)
    channel: np.ndarray  # (N,) sub-channel per node
    transmitters: np.ndarray  # (T,) nodes with an outgoing active link
    noise_w: float

    @classmethod
    def from_state(cls, state: NetworkState, scenario: Scenario) -> LinkSet:
        src, dst = scenario.session_endpoints()
        n = scenario.num_nodes
        links: dict[tuple[int, int], int] = {}
        uses: list[tuple[int, int]] = []
        for s in range(len(src)):
            if not state.session_active[s]:
                continue
            path = trace_path(state.next_hop[s], int(src[s]), int(dst[s]))
            if path is None:
                raise ValueError(f"session {scenario.sessions[s].id!r} has no route in next_hop")
            for a, b in itertools.pairwise(path):
                links.setdefault((a, b), len(links))
                uses.append((links[(a, b)], s))
        pairs = np.array(list(links), dtype=np.int64).reshape(-1, 2)
        tx, rx = pairs[:, 0], pairs[:, 1]
        routing = np.zeros((len(pairs), len(src)))
        for l_idx, s in uses:
            routing[l_idx, s] = 1.0
        channel = scenario_sub_bands(scenario, state.next_hop)
        zeta = channel_leakage_matrix(scenario.channel.num_channels, scenario.channel.adjacent_channel_leakage)
        transmitting = np.zeros(n, dtype=bool)
        transmitting[tx] = True
        cross = zeta[channel[None, :], channel[tx][:, None]] * state.gain[:, rx].T * transmitting[None, :]
        rows = np.arange(len(pairs))
        cross[rows, tx] = 0.0
        cross[rows, rx] = 0.0
        return cls(tx, rx, routing, state.gain[tx, rx].copy(), cross, channel, np.flatnonzero(transmitting),
                   state.noise_w)

    @property
    def num_links(self) -> int:
        return len(self.tx)

    def sinr(self, power_w: np.ndarray) -> np.ndarray:
        """(L,) SINR of every link at node powers ``power_w`` (N,)."""
        p = np.asarray(power_w, dtype=float)
        return self.direct_gain * p[self.tx] / (self.noise_w + self.cross_gain @ p)
