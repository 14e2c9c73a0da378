"""SINR over every node pair, with an FDM channel plan (MATH.md §1, paper eq. 1).

    sinr[i, k] = G[i,k]·p_i / (N + Σ_{j ∈ T∖{i,k}} ζ(c_j, c_i)·G[j,k]·p_j)

``gain[i, k]`` is from transmitter i to receiver k; c_j is transmitter j's sub-channel; ζ = 1 on the
same channel, the adjacent-channel leakage for |c_j − c_i| = 1 and 0 otherwise; T is the set of
interferers (the nodes transmitting this period, or every node in the paper-faithful mode). The
value is what link i→k *would* see, so it is defined for every pair whether or not i transmits.

Cost O(K·N²), in three steps that each work on a block of transmitter rows (so callers can split
the N² work across threads): the received powers R[j,k] = G[j,k]·p_j (:func:`signal_power_w`); per
channel c, the total arriving at each receiver, I_c[k] = Σ_{j∈T} ζ(c_j, c)·R[j,k], as column sums
(:func:`received_power_per_channel_w`, partial sums over blocks add up); and per link the removal
of its own transmitter, I[i,k] = I_{c_i}[k] − [i ∈ T]·R[i,k] (the j = k term vanishes because
G[k,k] = 0; :func:`link_interference_w`). The sums and the subtraction run in float64 on the very
same R values, so the cancellation is exact to ~1e-16 of the total even when the link's own signal
dominates. No BLAS call is involved: a matrix-vector product through a threaded BLAS was the
slowest and least predictable step on a shared 2-core machine.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.errors import ActionError, field_error
from swarm_env.radio.params import ChannelParams


def channel_leakage_matrix(num_channels: int, adjacent_leakage: float) -> np.ndarray:
    """(K, K) ζ: 1 on the diagonal, the leakage on the first off-diagonals, 0 elsewhere."""
    idx = np.arange(num_channels)
    gap = np.abs(idx[:, None] - idx[None, :])
    return np.where(gap == 0, 1.0, np.where(gap == 1, float(adjacent_leakage), 0.0))


def interferer_mask(transmitting: ArrayLike, params: ChannelParams) -> np.ndarray:
    """Bool (N,): who adds interference — the transmitting nodes, or all nodes ("all" mode)."""
    active = np.asarray(transmitting, dtype=bool)
    if params.interferers == "all":
        return np.ones_like(active)
    return active


def check_radio_inputs(
    num_nodes: int, tx_power_w: ArrayLike, transmitting: ArrayLike, channel: ArrayLike, params: ChannelParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate per-node power (W, ≥ 0), transmit flags and sub-channels; return typed arrays."""
    power = np.asarray(tx_power_w, dtype=np.float64)
    if power.shape != (num_nodes,):
        raise field_error("tx_power_w", power.shape, f"shape ({num_nodes},)", cls=ActionError)
    if not np.all(np.isfinite(power) & (power >= 0.0)):
        bad = int(np.flatnonzero(~(np.isfinite(power) & (power >= 0.0)))[0])
        raise field_error(f"tx_power_w[{bad}]", float(power[bad]), "a finite power >= 0 (W)", cls=ActionError)
    active = np.asarray(transmitting)
    if active.shape != (num_nodes,):
        raise field_error("transmitting", active.shape, f"shape ({num_nodes},)", cls=ActionError)
    active = active.astype(bool)
    chan = np.asarray(channel)
    if chan.shape != (num_nodes,) or (chan.size and not np.issubdtype(chan.dtype, np.integer)):
        raise field_error(
            "channel", f"{chan.dtype}{chan.shape}", f"an int array of shape ({num_nodes},)", cls=ActionError
        )
    if chan.size and (chan.min() < 0 or chan.max() >= params.num_channels):
        bad = int(np.flatnonzero((chan < 0) | (chan >= params.num_channels))[0])
        raise field_error(f"channel[{bad}]", int(chan[bad]), f"0 .. {params.num_channels - 1}", cls=ActionError)
    return power, active, chan.astype(np.intp)


def signal_power_w(gain_rows: np.ndarray, tx_power_rows_w: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """R[i, k] = G[i,k]·p_i, the power (W, float64) receiver k gets from transmitter i.

    Leading axes (a batch of worlds, ``(..., rows, N)`` with powers ``(..., rows)``) broadcast."""
    return np.multiply(gain_rows, tx_power_rows_w[..., :, None], out=out, dtype=np.float64)


def received_power_per_channel_w(
    signal_rows_w: np.ndarray, interferer_rows: np.ndarray, channel_rows: np.ndarray, params: ChannelParams
) -> np.ndarray:
    """(K, N) float64: I_c[k] = Σ_j ζ(c_j, c)·R[j,k] over the interferers j among the rows given.

    Linear in the rows, so the totals over all transmitters are the sum over any row blocks. With
    leading axes (``(..., rows, N)`` signals, ``(..., rows)`` flags and channels) it is ``(..., K, N)``.
    """
    num_channels = params.num_channels
    lead = signal_rows_w.shape[:-2]
    per_source = np.zeros((*lead, num_channels, signal_rows_w.shape[-1]))
    for c in range(num_channels):
        rows = interferer_rows if num_channels == 1 else interferer_rows & (channel_rows == c)
        if rows.all():
            np.sum(signal_rows_w, axis=-2, out=per_source[..., c, :])
        elif rows.any():
            np.add.reduce(signal_rows_w, axis=-2, where=rows[..., None], out=per_source[..., c, :])
    if num_channels == 1:
        return per_source
    zeta = channel_leakage_matrix(num_channels, params.adjacent_channel_leakage)
    return zeta.T @ per_source


def link_interference_w(
    per_channel_w: np.ndarray,
    signal_rows_w: np.ndarray,
    interferer_rows: np.ndarray,
    channel_rows: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """I[i, k] = I_{c_i}[k] − [i ∈ T]·R[i,k] for the transmitter rows given (float64, W); leading
    axes as in `received_power_per_channel_w`."""
    if per_channel_w.shape[-2] == 1:
        total = per_channel_w[..., 0:1, :]
    elif per_channel_w.ndim == 2:
        total = per_channel_w[channel_rows]
    else:
        total = np.take_along_axis(per_channel_w, channel_rows[..., :, None], axis=-2)
    if interferer_rows.all():
        result = np.subtract(total, signal_rows_w, out=out)
    else:
        result = np.multiply(signal_rows_w, interferer_rows[..., :, None], out=out)
        np.subtract(total, result, out=result)
    # rounding can leave −1e-16 of the total where the own term dominated
    return np.maximum(result, 0.0, out=result)


def sinr_from_interference(
    signal_rows_w: np.ndarray,
    interference_rows_w: np.ndarray,
    noise_w: float,
    out: np.ndarray | None = None,
    scratch: np.ndarray | None = None,
) -> np.ndarray:
    """SINR = R / (N + I), linear float64; ``out`` may be ``signal_rows_w`` itself, ``scratch`` (a
    float64 array of the same shape) holds the denominator instead of a fresh temporary."""
    return np.divide(signal_rows_w, np.add(interference_rows_w, noise_w, out=scratch), out=out)


def interference_matrix_w(
    gain: np.ndarray,
    tx_power_w: ArrayLike,
    transmitting: ArrayLike,
    channel: ArrayLike,
    params: ChannelParams,
) -> np.ndarray:
    """(N, N) float64 interference seen by link i→k, in W (diagonal 0)."""
    return sinr_matrix(gain, tx_power_w, transmitting, channel, 1.0, params)[1]


def sinr_matrix(
    gain: np.ndarray,
    tx_power_w: ArrayLike,
    transmitting: ArrayLike,
    channel: ArrayLike,
    noise_w: float,
    params: ChannelParams,
) -> tuple[np.ndarray, np.ndarray]:
    """(sinr, interference_w), both (N, N) float64 with zero diagonals, for any gain matrix."""
    gain = _check_gain(gain)
    power, active, chan = check_radio_inputs(gain.shape[0], tx_power_w, transmitting, channel, params)
    interferers = interferer_mask(active, params)
    signal = signal_power_w(gain, power)
    per_channel = received_power_per_channel_w(signal, interferers, chan, params)
    interference = link_interference_w(per_channel, signal, interferers, chan)
    np.fill_diagonal(interference, 0.0)
    sinr = sinr_from_interference(signal, interference, noise_w, out=signal)
    np.fill_diagonal(sinr, 0.0)
    return sinr, interference


def link_coupling_matrix(
    gain: np.ndarray,
    link_tx: ArrayLike,
    link_rx: ArrayLike,
    link_channel: ArrayLike,
    params: ChannelParams,
) -> tuple[np.ndarray, np.ndarray]:
    """Link form for optimizers: SINR_l = g_l·p_l / (N + (F·p)_l) with one power per link.

    Returns ``(g, F)``: g_l = G[tx_l, rx_l], and F[l, m] = ζ(c_m, c_l)·G[tx_m, rx_l] for links m
    whose transmitter is neither tx_l nor rx_l (a node never interferes with its own link), else 0.
    Every link in the list is taken as active. This is the same interference sum as
    :func:`interference_matrix_w`, restricted to the transmitters of the listed links.
    """
    gain = _check_gain(gain)
    tx = np.asarray(link_tx, dtype=np.intp)
    rx = np.asarray(link_rx, dtype=np.intp)
    ch = np.asarray(link_channel, dtype=np.intp)
    if not (tx.shape == rx.shape == ch.shape) or tx.ndim != 1:
        raise ValueError("link_tx, link_rx and link_channel must be 1-D arrays of one length")
    if ch.size and (ch.min() < 0 or ch.max() >= params.num_channels):
        raise ValueError(f"link_channel must lie in 0 .. {params.num_channels - 1}")
    zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
    coupling = zeta[ch[None, :], ch[:, None]] * gain[tx[None, :], rx[:, None]].astype(np.float64)
    excluded = (tx[None, :] == tx[:, None]) | (tx[None, :] == rx[:, None])
    coupling[excluded] = 0.0
    return gain[tx, rx].astype(np.float64), coupling


def _check_gain(gain: np.ndarray) -> np.ndarray:
    gain = np.asarray(gain)
    if gain.ndim != 2 or gain.shape[0] != gain.shape[1]:
        raise ValueError(f"gain must be a square (N, N) matrix; got shape {gain.shape}")
    if np.any(np.diagonal(gain) != 0):
        raise ValueError("gain must have a zero diagonal (a node does not receive itself)")
    return gain
