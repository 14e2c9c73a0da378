"""Goodput of links that carry traffic, averaged over which interferers are on the air.

Nodes share the band without coordination: node j transmits during a fraction a_j of the period
(its airtime), independently of the others. A packet on link i → k is hit by interferer j only
while j transmits, so its success probability is the expectation of ``1 − PER`` over the on/off
states of the interferers, not ``1 − PER`` at the mean interference power. Because the GMSK curve
is a cliff, the two differ a lot: a strong interferer on the air 30 % of the time costs about 30 %
of the packets, while its mean power (30 % of it) may still sink every packet.

For each link we enumerate exactly the 2^m on/off states of its m strongest interferers
(m ≤ ``max_enumerated``) and add the others at their mean power a_j·I_j. With m ≥ N − 2 (every
interferer, e.g. the paper's 8-node scenarios with the default m = 6) the result is the exact
expectation under independent random access.
"""

from __future__ import annotations

import numpy as np

from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.sinr import channel_leakage_matrix

DEFAULT_MAX_ENUMERATED = 6


def link_interference_terms_w(
    gain: np.ndarray,
    tx_power_w: np.ndarray,
    channel: np.ndarray,
    links: np.ndarray,
    params: ChannelParams,
) -> np.ndarray:
    """(L, N) interference power each node j puts on link l = (i, k) *while j transmits* (0 for i, k)."""
    tx, rx = links[:, 0], links[:, 1]
    zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
    leak = zeta[channel[None, :], channel[tx][:, None]]  # (L, N): ζ(c_j, c_i)
    terms = leak * np.asarray(gain, dtype=np.float64)[:, rx].T * tx_power_w[None, :]
    rows = np.arange(len(links))
    terms[rows, tx] = 0.0
    terms[rows, rx] = 0.0
    return terms


def route_link_goodput(params: ChannelParams, gain: np.ndarray, tx_power_w: np.ndarray, on_air: np.ndarray,
                       channel: np.ndarray, links: list[tuple[int, int]],
                       noise_w: float) -> dict[tuple[int, int], float]:
    """{(tx, rx): goodput} of ``links`` with the 0/1 ``on_air`` radios on the air (FDM: deterministic)
    — the figure the env's data plane uses, for searches and calibrations."""
    values = expected_link_goodput_bps(gain, tx_power_w, on_air, channel, np.array(links, dtype=np.int64),
                                       noise_w, params)
    return {link: float(v) for link, v in zip(links, values, strict=True)}


def expected_link_goodput_bps(
    gain: np.ndarray,
    tx_power_w: np.ndarray,
    activity: np.ndarray,
    channel: np.ndarray,
    links: np.ndarray,
    noise_w: float,
    params: ChannelParams,
    max_enumerated: int = DEFAULT_MAX_ENUMERATED,
) -> np.ndarray:
    """(L,) expected GMSK goodput of the links ``links`` ((L, 2) transmitter, receiver indices).

    ``activity[j]`` ∈ [0, 1] is the fraction of time node j transmits ("all" interferer mode
    counts every node as always on, like the SINR matrix does).
    """
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    if links.shape[0] == 0:
        return np.zeros(0)
    act = np.clip(np.asarray(activity, dtype=np.float64), 0.0, 1.0)
    if params.interferers == "all":
        act = np.ones_like(act)
    power = np.asarray(tx_power_w, dtype=np.float64)
    terms = link_interference_terms_w(gain, power, np.asarray(channel, dtype=np.int64), links, params)
    signal = np.asarray(gain, dtype=np.float64)[links[:, 0], links[:, 1]] * power[links[:, 0]]
    # the strongest *expected* interferers are enumerated; the rest enter at their mean power. Radios
    # that are on or off all period (the FDM world) have one state: their mean power is exact.
    on_or_off = bool(np.all((act == 0.0) | (act == 1.0)))
    m = 0 if on_or_off else int(min(max_enumerated, max(terms.shape[1] - 2, 0)))
    weighted = terms * act[None, :]
    order = np.argsort(-weighted, axis=1)[:, :m]  # (L, m)
    rows = np.arange(len(links))[:, None]
    top_power = terms[rows, order]  # (L, m) power while on
    top_act = act[order]  # (L, m)
    rest_mean = weighted.sum(axis=1) - weighted[rows, order].sum(axis=1)
    states = ((np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1).astype(np.float64)  # (2^m, m)
    interference = noise_w + rest_mean[:, None] + top_power @ states.T  # (L, 2^m)
    prob = np.prod(np.where(states[None, :, :] > 0, top_act[:, None, :], 1.0 - top_act[:, None, :]), axis=2)
    goodput = gmsk_goodput_bps(signal[:, None] / interference, params)
    return np.sum(prob * goodput, axis=1)
