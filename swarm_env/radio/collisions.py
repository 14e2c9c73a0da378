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
from numba import njit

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
    leak = zeta[channel, :].T[channel[tx]]  # (L, N): ζ(c_j, c_i), one row per transmitter's channel
    # the gains into each receiver, converted after the gather (float32 → float64 is exact)
    into_rx = np.ascontiguousarray(np.asarray(gain)[:, rx].T, dtype=np.float64)
    terms = leak * into_rx * tx_power_w[None, :]
    rows = np.arange(len(links))
    terms[rows, tx] = 0.0
    terms[rows, rx] = 0.0
    return terms


def link_signal_w(gain: np.ndarray, tx_power_w: np.ndarray, links: np.ndarray) -> np.ndarray:
    """(L,) received signal power of each link (i, k): G_ik · p_i."""
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    return np.asarray(gain)[links[:, 0], links[:, 1]].astype(np.float64) * np.asarray(
        tx_power_w, dtype=np.float64)[links[:, 0]]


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
    power = np.asarray(tx_power_w, dtype=np.float64)
    terms = link_interference_terms_w(gain, power, np.asarray(channel, dtype=np.int64), links, params)
    return expected_goodput_from_terms(terms, link_signal_w(gain, power, links), activity, noise_w, params,
                                       max_enumerated)


def expected_goodput_from_terms(
    terms: np.ndarray,
    signal_w: np.ndarray,
    activity: np.ndarray,
    noise_w: float,
    params: ChannelParams,
    max_enumerated: int = DEFAULT_MAX_ENUMERATED,
) -> np.ndarray:
    """`expected_link_goodput_bps` from the links' `link_interference_terms_w` and `link_signal_w`,
    for callers that evaluate one set of links at several activities (the env's airtime passes)."""
    if terms.shape[0] == 0:
        return np.zeros(0)
    act = np.clip(np.asarray(activity, dtype=np.float64), 0.0, 1.0)
    if params.interferers == "all":
        act = np.ones_like(act)
    # the strongest *expected* interferers are enumerated; the rest enter at their mean power. Radios
    # that are on or off all period (the FDM world) have one state: their mean power is exact.
    on_or_off = bool(np.all((act == 0.0) | (act == 1.0)))
    m = 0 if on_or_off else enumeration_depth(terms.shape[1], max_enumerated)
    return expected_goodput_rows(terms, signal_w, np.broadcast_to(act, terms.shape), noise_w, params, m)


def enumeration_depth(num_nodes: int, max_enumerated: int = DEFAULT_MAX_ENUMERATED) -> int:
    """How many interferers a link's expectation enumerates when some radio is on the air for only
    part of the period: ``max_enumerated``, at most every node but the link's two ends."""
    return int(min(max_enumerated, max(num_nodes - 2, 0)))


def expected_goodput_rows(terms: np.ndarray, signal_w: np.ndarray, activity_rows: np.ndarray, noise_w: float,
                          params: ChannelParams, m: int) -> np.ndarray:
    """(L,) the expected goodput of each link (row) with its own activity row (L, N) (already
    clipped) and ``m`` enumerated interferers: the core of `expected_goodput_from_terms`, which the
    batched world calls with each row's world's activities."""
    act = activity_rows
    signal = signal_w
    weighted = terms * act
    order = strongest_columns(weighted, m)  # (L, m)
    rows = np.arange(terms.shape[0])[:, None]
    top_power = terms[rows, order]  # (L, m) power while on
    top_act = act[rows, order]  # (L, m)
    rest_mean = weighted.sum(axis=1) - weighted[rows, order].sum(axis=1)
    states = ((np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1).astype(np.float64)  # (2^m, m)
    interference = noise_w + rest_mean[:, None] + top_power @ states.T  # (L, 2^m)
    prob = _state_probabilities(top_act, states > 0)
    goodput = gmsk_goodput_bps(signal[:, None] / interference, params)
    return np.sum(prob * goodput, axis=1)


def _state_probabilities(top_act: np.ndarray, on: np.ndarray) -> np.ndarray:
    """(L, 2^m) probability of each on/off state of the m enumerated interferers: the product over
    them, left to right, of a_j (on) or 1 − a_j (off)."""
    if top_act.shape[1] == 0:
        return np.ones((top_act.shape[0], 1))
    return _state_products(np.ascontiguousarray(top_act, dtype=np.float64), np.ascontiguousarray(on))


@njit(cache=True)
def _state_products(top_act, on):
    rows, m = top_act.shape
    states = on.shape[0]
    prob = np.empty((rows, states))
    for r in range(rows):
        for t in range(states):
            p = top_act[r, 0] if on[t, 0] else 1.0 - top_act[r, 0]
            for b in range(1, m):
                p *= top_act[r, b] if on[t, b] else 1.0 - top_act[r, b]
            prob[r, t] = p
    return prob


def strongest_columns(values: np.ndarray, m: int) -> np.ndarray:
    """``np.argsort(-values, axis=1)[:, :m]`` for finite values >= 0, without sorting whole rows.

    Where a row's m + 1 largest values are distinct (or its m largest are, and the rest are 0),
    those m columns in descending order are what any sort returns; one compiled pass per row finds
    them (`_top_columns`). Other rows (ties, fewer than m non-zero values) are sorted with
    ``np.argsort`` itself, so that its tie order is kept.
    """
    rows, cols = values.shape
    if m == 0:
        return np.zeros((rows, 0), dtype=np.intp)
    if m >= cols or rows == 0:
        return np.argsort(-values, axis=1)[:, :m]
    out, distinct = _top_columns(np.ascontiguousarray(values, dtype=np.float64), m)
    ties = np.flatnonzero(~distinct)
    if ties.size:
        out[ties] = np.argsort(-values[ties], axis=1)[:, :m]
    return out


@njit(cache=True)
def _top_columns(values, m):
    """Each row's m largest positive values' columns, largest first, and whether the row's m + 1
    largest values (0 where it has fewer positive ones) are strictly decreasing."""
    rows, cols = values.shape
    k = m + 1
    out = np.empty((rows, m), dtype=np.intp)
    distinct = np.empty(rows, dtype=np.bool_)
    top = np.empty(k)
    top_col = np.empty(k, dtype=np.intp)
    for r in range(rows):
        top[:] = 0.0
        top_col[:] = 0
        for c in range(cols):
            v = values[r, c]
            if v > top[m]:
                j = m
                while j > 0 and v > top[j - 1]:
                    top[j] = top[j - 1]
                    top_col[j] = top_col[j - 1]
                    j -= 1
                top[j] = v
                top_col[j] = c
        ok = True
        for j in range(m):
            ok = ok and top[j] > top[j + 1]
            out[r, j] = top_col[j]
        distinct[r] = ok
    return out, distinct
