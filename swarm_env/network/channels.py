"""The FDM channel plan: which sub-band each transmitter uses this period (MATH.md §2).

Each radio transmits on one sub-band at a time; receivers channelize the whole plan, so a receiver
decodes every in-link that sits on its own sub-band. A plan must never give two in-links of one
receiver the same sub-band at once: a single-channel receiver decodes one co-channel stream at a
time, and no power vector lets both decode (best common SIR 0 dB). The rule, evaluated on the
current routes every period:

1. base band: a pinned link's band (the scenario's ``sub_band_plan.pinned``, validated to be
   conflict-free), else a controller's requested band (when a directive opts in the MAC layer),
   else the hop index of the node on the first (lowest-index) session it forwards, mod K — so the
   hops of one path alternate while the sessions' parallel hops share bands and interfere;
   a requested band moves only off a hard conflict;
2. conflicts: transmitters are visited pinned first, then by (session, hop). One whose band is
   already taken by another transmitter into one of its receivers must move (hard); one whose band
   is reused near a co-band receiver should move (soft: a co-band transmitter one or two hops from
   a receiver is the interferer an FDM plan keeps off the band). Reuse is weighted 2 for a
   transmitter two hops upstream or downstream (t → j → i: i would hit j; i → k → m: m would hit
   k; one hop away) and 1 for a transmitter into it or one of its own receivers (two hops away);
   it takes the free band with the least reuse (its base band, then the lowest index, on a tie).
   On one chain the hop index mod K ≥ 3 already meets both; where paths merge (two sources into
   one relay) the second source no longer lands on the relay's own band, and a relay two hops on
   avoids the sources' bands.

A transmitter has at most S receivers (one next hop per session) and a receiver at most S
in-links, so with K ≥ S·(S − 1) + 1 sub-bands a free band always exists and the plan is
conflict-free by construction (K = 3 for two sessions). With fewer, the rule is best effort and
:func:`in_link_conflicts` reports what is left. Nodes that forward nothing sit on band 0.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.network.routing import hop_indices

if TYPE_CHECKING:
    from swarm_env.scenario import Scenario


def guaranteed_sub_bands(num_sessions: int) -> int:
    """The smallest K for which the rule is conflict-free on any single-path routes: S·(S − 1) + 1."""
    return num_sessions * (num_sessions - 1) + 1


def out_links(
    next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike, *, hop_index: ArrayLike | None = None
) -> dict[int, list[tuple[int, int, int]]]:
    """transmitter -> [(session, hop index, receiver)] over the sessions' working paths, in session order.

    ``hop_index``: the table's `hop_indices`, where the caller has them already."""
    table = np.asarray(next_hop)
    hops = hop_indices(table, sources, destinations) if hop_index is None else np.asarray(hop_index)
    links: dict[int, list[tuple[int, int, int]]] = {}
    dst = np.asarray(destinations)
    for s in range(hops.shape[0]):
        on = np.flatnonzero(hops[s] >= 0)
        for i in on[np.argsort(hops[s][on])]:
            if int(i) == int(dst[s]):
                continue
            links.setdefault(int(i), []).append((s, int(hops[s, i]), int(table[s, i])))
    return links


def assign_sub_bands(
    next_hop: ArrayLike,
    sources: ArrayLike,
    destinations: ArrayLike,
    num_channels: int,
    *,
    pinned: Mapping[tuple[int, int], int] | None = None,
    requested: ArrayLike | None = None,
    hop_index: ArrayLike | None = None,
) -> np.ndarray:
    """(N,) int sub-band of every node under the plan in the module docstring.

    ``pinned`` maps (transmitter, receiver) node indices to a band: the transmitter uses it while
    that link is its first out-link. ``requested`` (N,) holds a controller's band per node, −1 where
    the controller leaves the rule in charge.
    """
    table = np.asarray(next_hop)
    n = table.shape[1]
    band = np.zeros(n, dtype=np.int64)
    if num_channels == 1:
        return band
    pinned = dict(pinned or {})
    wish = np.full(n, -1, dtype=np.int64) if requested is None else np.asarray(requested, dtype=np.int64)
    links = out_links(table, sources, destinations, hop_index=hop_index)
    fixed: set[int] = set()
    chosen: set[int] = set()  # a controller's request: moved only off a hard conflict
    order: list[tuple[int, int, int, int]] = []  # (not pinned, session, hop, node)
    for i, outs in links.items():
        s, h, k = outs[0]
        if (i, k) in pinned:
            band[i] = pinned[(i, k)]
            fixed.add(i)
        elif 0 <= wish[i] < num_channels:
            band[i] = wish[i]
            chosen.add(i)
        else:
            band[i] = h % num_channels
        order.append((0 if i in fixed else 1, s, h, i))
    receivers = {i: {k for _, _, k in outs} for i, outs in links.items()}
    into: dict[int, list[int]] = {}
    for i, ks in receivers.items():
        for k in ks:
            into.setdefault(k, []).append(i)
    placed: set[int] = set()
    for _, _, _, i in sorted(order):
        rivals = {j for k in receivers[i] for j in into[k] if j != i and j in placed}
        taken = {int(band[j]) for j in rivals}
        if i not in fixed:
            reuse = _reuse_weights(i, band, receivers, into, placed, num_channels)
            free = [c for c in range(num_channels) if c not in taken]
            if free and (int(band[i]) in taken or (i not in chosen and reuse[int(band[i])] > 0)):
                # the least reuse; the base band, then the lowest index, on a tie
                band[i] = min(free, key=lambda c: (reuse[c], c != int(band[i]), c))
        placed.add(i)
    return band


def _reuse_weights(i: int, band: np.ndarray, receivers: Mapping[int, set[int]], into: Mapping[int, list[int]],
                   placed: set[int], num_channels: int) -> list[int]:
    """Per band, how badly transmitter i would reuse it near a co-band receiver (placed nodes only):
    2 for each transmitter two hops upstream (t → j → i: on t's band i hits j, one hop away) and two
    hops downstream (i → k → m: m hits k, which receives i), 1 for each transmitter into i (j → i: j
    hits i's receivers two hops away) and for each of i's receivers that transmits (i hits that
    receiver's receivers two hops away)."""
    weight = [0] * num_channels
    for j in into.get(i, []):
        if j in placed:
            weight[int(band[j])] += 1
        for t in into.get(j, []):
            if t in placed and t != i:
                weight[int(band[t])] += 2
    for k in receivers[i]:
        if k in placed:
            weight[int(band[k])] += 1
        for m in receivers.get(k, ()):
            if m in placed and m != i:  # i → k → m: on m's band, m hits k, which receives i
                weight[int(band[m])] += 2
    return weight


def in_link_conflicts(
    next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike, band: ArrayLike
) -> list[tuple[int, int, int]]:
    """(receiver, transmitter, transmitter) triples where two in-links of one receiver share a band."""
    chan = np.asarray(band)
    into: dict[int, set[int]] = {}
    for i, outs in out_links(next_hop, sources, destinations).items():
        for _, _, k in outs:
            into.setdefault(k, set()).add(i)
    found = []
    for k, txs in sorted(into.items()):
        ordered = sorted(txs)
        for a, i in enumerate(ordered):
            for j in ordered[a + 1:]:
                if chan[i] == chan[j]:
                    found.append((k, i, j))
    return found


def fdm_channels(next_hop: ArrayLike, sources: ArrayLike, destinations: ArrayLike, num_channels: int, *,
                 hop_index: ArrayLike | None = None) -> np.ndarray:
    """The earlier plan, hop index of the first session mod K, without conflict resolution.

    Degenerate (it can give two in-links of one receiver one sub-band, MATH.md §2); still what the
    random-access world uses until the registered scenarios move to the FDM world (issue 17).
    """
    table = np.asarray(next_hop)
    n = table.shape[1]
    channel = np.zeros(n, dtype=np.int64)
    if num_channels == 1:
        return channel
    hops = hop_indices(table, sources, destinations) if hop_index is None else np.asarray(hop_index)
    assigned = np.zeros(n, dtype=bool)
    for s in range(hops.shape[0]):
        on = (hops[s] >= 0) & ~assigned
        channel[on] = hops[s][on] % num_channels
        assigned |= on
    return channel


def scenario_sub_bands(scenario: Scenario, next_hop: ArrayLike, requested: ArrayLike | None = None, *,
                       hop_index: ArrayLike | None = None) -> np.ndarray:
    """The sub-bands the world gives every node of ``scenario`` on the routes ``next_hop``: the plan
    of the module docstring in the FDM world, the earlier hop-index rule under random access. The
    env, the controllers' models and the reference all call this, so they agree. ``hop_index``: the
    table's `hop_indices`, where the caller has them already."""
    sources, destinations = scenario.session_endpoints()
    k = scenario.channel.num_channels
    if scenario.channel.mac != "fdm":
        return fdm_channels(next_hop, sources, destinations, k, hop_index=hop_index)
    return assign_sub_bands(next_hop, sources, destinations, k, pinned=scenario.pinned_sub_bands(),
                            requested=requested, hop_index=hop_index)
