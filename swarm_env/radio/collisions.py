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

from collections.abc import Callable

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
    signal = signal_w
    terms = np.ascontiguousarray(terms, dtype=np.float64)
    act, act_row = _activity_table(activity_rows)
    # one pass per row: the weighted terms a_j·I_j, their sum (numpy's pairwise order) and the m largest
    order, distinct, total = _weighted_rows(terms, act, act_row, m)
    order = _argsort_tie_rows(order, distinct, lambda tied: terms[tied] * act[act_row[tied]], m)
    rows = np.arange(terms.shape[0])[:, None]
    top_power = terms[rows, order]  # (L, m) power while on
    top_act = act[act_row[:, None], order]  # (L, m)
    rest_mean = total - (top_power * top_act).sum(axis=1)
    states = ((np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1).astype(np.float64)  # (2^m, m)
    interference = noise_w + rest_mean[:, None] + top_power @ states.T  # (L, 2^m)
    prob = _state_probabilities(top_act, states > 0)
    goodput = gmsk_goodput_bps(signal[:, None] / interference, params)
    return np.sum(prob * goodput, axis=1)


def _activity_table(activity_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, N) distinct activity rows and (L,) the row each link reads: one row when every link sees the
    same activities (a broadcast, as the single world passes them), else the rows themselves."""
    rows = np.asarray(activity_rows, dtype=np.float64)
    if rows.shape[0] and rows.strides[0] == 0:
        return np.array(rows[:1]), np.zeros(rows.shape[0], dtype=np.int64)  # a writable copy: one signature
    return np.require(rows, requirements=("C", "W")), np.arange(rows.shape[0], dtype=np.int64)


@njit(cache=True)
def _pairwise_leaf(a, lo, n):
    """numpy's pairwise sum of a block of at most 128 values: sequential below 8, else eight running
    sums combined as a tree, then the remainder."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r = a[lo:lo + 8].copy()
    i = 8
    while i < n - (n % 8):
        for k in range(8):
            r[k] += a[lo + i + k]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo + n]`` (its reduction of a contiguous float64 row), operation
    for operation, so the row sums here equal ``arr.sum(axis=1)`` bit for bit: blocks over 128 split at
    half (rounded down to a multiple of 8), the two halves' sums added. The recursion runs on explicit
    stacks (numba cannot cache a recursive function)."""
    if n <= 128:
        return _pairwise_leaf(a, lo, n)
    frame_lo = np.empty(64, dtype=np.int64)
    frame_n = np.empty(64, dtype=np.int64)
    frame_state = np.empty(64, dtype=np.int64)  # 0: split next, 1: left half summed, 2: both summed
    values = np.empty(64)
    frames = 1
    count = 0
    frame_lo[0], frame_n[0], frame_state[0] = lo, n, 0
    while frames:
        f = frames - 1
        start, size = frame_lo[f], frame_n[f]
        if size <= 128:
            values[count] = _pairwise_leaf(a, start, size)
            count += 1
            frames -= 1
            continue
        half = size // 2
        half -= half % 8
        if frame_state[f] == 0:
            frame_state[f] = 1
            frame_lo[frames], frame_n[frames], frame_state[frames] = start, half, 0
            frames += 1
        elif frame_state[f] == 1:
            frame_state[f] = 2
            frame_lo[frames], frame_n[frames], frame_state[frames] = start + half, size - half, 0
            frames += 1
        else:
            values[count - 2] = values[count - 2] + values[count - 1]
            count -= 1
            frames -= 1
    return values[0]


@njit(cache=True)
def _weighted_rows(terms, act, act_row, m):
    """Per link row: the m columns of the largest weighted terms ``terms·act`` (largest first), whether
    those m + 1 largest are distinct (`_row_top`), and the row's sum of weighted terms."""
    rows, cols = terms.shape
    order = np.zeros((rows, m), dtype=np.intp)
    distinct = np.ones(rows, dtype=np.bool_)
    total = np.empty(rows)
    buf = np.empty(cols)
    top = np.empty(m + 1)
    top_col = np.empty(m + 1, dtype=np.intp)
    for r in range(rows):
        a = act_row[r]
        for c in range(cols):
            buf[c] = terms[r, c] * act[a, c]
        total[r] = _pairwise_sum(buf, 0, cols)
        if m == 0:
            continue
        if m >= cols:
            distinct[r] = False
            continue
        distinct[r] = _row_top(buf, m, top, top_col, order[r])
    return order, distinct, total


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
    them (`_weighted_rows` with unit weights, exact). Other rows (ties, fewer than m non-zero values)
    are sorted with ``np.argsort`` itself, so that its tie order is kept.
    """
    rows, cols = values.shape
    if m == 0:
        return np.zeros((rows, 0), dtype=np.intp)
    if m >= cols or rows == 0:
        return np.argsort(-values, axis=1)[:, :m]
    values = np.ascontiguousarray(values, dtype=np.float64)
    order, distinct, _ = _weighted_rows(values, np.ones((1, cols)), np.zeros(rows, dtype=np.int64), m)
    return _argsort_tie_rows(order, distinct, lambda tied: values[tied], m)


def _argsort_tie_rows(order: np.ndarray, distinct: np.ndarray, rows_of: Callable[[np.ndarray], np.ndarray],
                      m: int) -> np.ndarray:
    """``order`` with the rows that are not ``distinct`` replaced by ``np.argsort``'s first m columns
    of ``rows_of(those rows)`` (its tie order, which the compiled pass does not reproduce)."""
    ties = np.flatnonzero(~distinct)
    if ties.size:
        order[ties] = np.argsort(-rows_of(ties), axis=1)[:, :m]
    return order


@njit(cache=True)
def _row_top(row, m, top, top_col, out):
    """Write the columns of ``row``'s m largest positive values, largest first, into ``out``; return
    whether its m + 1 largest values (0 where it has fewer positive ones) are strictly decreasing.
    ``top`` and ``top_col`` (m + 1 entries) are scratch."""
    top[:] = 0.0
    top_col[:] = 0
    for c in range(row.size):
        v = row[c]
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
        out[j] = top_col[j]
    return ok
