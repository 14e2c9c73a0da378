"""A scenario's calibration, from gains alone (MATH.md §2 and §5): what the geometry lets control do.

No controller takes part: everything here follows from the scenario's path loss, obstacles, noise,
shadowing draw (per seed) and channel plan. For every candidate link (in radio range at full power)
it gives the SNR at p_max; for every pair of candidate routes of the sessions it applies the channel
plan and, for each co-channel link set (links on one sub-band at the same time, distinct
transmitters and receivers, a relay's out-links taken one at a time), the Foschini–Miljanic best
common SIR 1/ρ(F̂) (the largest SIR every link of the set reaches at once, with powers unbounded)
and the SIR and I/N at all-p_max. Power control can decide an outcome only where 1/ρ(F̂) lies above
the decoding threshold while all-p_max leaves some link below it.

:func:`check_criteria` tests the physical criteria a scenario states it meets (``CRITERIA``), e.g.
"the direct source→destination link cannot carry traffic" or "motion can raise SINR". Print a
table with ``python -m swarm_env.scenarios.calibration s3``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm_env.network.channels import assign_sub_bands
from swarm_env.radio.gmsk import sinr_for_packet_error_rate
from swarm_env.radio.model import RadioModel
from swarm_env.radio.noise import noise_w as effective_noise_w
from swarm_env.radio.range import in_radio_range
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

DEFAULT_MAX_HOPS = 5
DEFAULT_MAX_ROUTES = 12  # candidate routes kept per session (fewest hops first, then strongest link)
INTERFERENCE_LIMITED_DB = 10.0  # "I ≫ N": the interference at p_max at least this far above noise
ROUTE_COST_SPREAD_DB = 3.0  # two routes "differ in interference cost" by at least this much

# what each registered scenario tests (MATH.md §5), as criteria names checked by check_criteria
CRITERIA: dict[str, tuple[str, ...]] = {
    "toy": ("multi_hop", "route_choice"),
    "s1": ("multi_hop", "route_choice"),
    "s2": ("multi_hop", "route_choice", "nlos_route"),
    "s3": ("multi_hop", "power_control"),
    "s4": ("multi_hop", "shared_relay"),
    "s5": ("multi_hop", "motion"),
    "s6": ("multi_hop", "motion"),
}


def _db(x: float) -> float:
    return 10.0 * math.log10(x) if x > 0 else -math.inf


@dataclass(frozen=True)
class CoChannelSet:
    """Links on one sub-band at the same time under one pair of routes."""

    sub_band: int
    links: tuple[tuple[int, int], ...]
    best_common_sir_db: float  # 1/ρ(F̂): +inf for a single link (or one-way interference)
    best_common_sinr_db: float  # the same with noise and each node's power box
    min_sir_at_pmax_db: float  # the worst link's SIR with every transmitter at p_max (noise-free)
    min_sinr_at_pmax_db: float  # the same with noise
    max_i_over_n_db: float  # the strongest interference at p_max over noise


@dataclass(frozen=True)
class RouteCombo:
    """One candidate route per session, the sub-bands the plan gives it, and its co-channel sets."""

    paths: tuple[tuple[int, ...], ...]
    sub_band: np.ndarray
    sets: tuple[CoChannelSet, ...]
    link_sinr_at_pmax_db: dict[tuple[int, int], float]  # every link of the combo, worst over its sets
    link_i_over_n_db: dict[tuple[int, int], float]

    @property
    def hops(self) -> int:
        return sum(len(p) - 1 for p in self.paths)

    @property
    def min_sinr_at_pmax_db(self) -> float:
        return min(self.link_sinr_at_pmax_db.values())

    @property
    def best_common_sir_db(self) -> float:
        """The worst set's 1/ρ(F̂): the SIR every link of the combo can reach at once."""
        return min((s.best_common_sir_db for s in self.sets), default=math.inf)

    @property
    def best_common_sinr_db(self) -> float:
        """The worst set's best common SINR within the power boxes: what power control can reach."""
        return min((s.best_common_sinr_db for s in self.sets), default=math.inf)


@dataclass(frozen=True)
class Calibration:
    """Everything :func:`calibrate` measured on one scenario and seed."""

    scenario: Scenario
    seed: int
    positions_m: np.ndarray
    gain: np.ndarray
    noise_w: float
    p_max_w: np.ndarray
    threshold_db: float  # SINR at 10 % packet error rate
    useless_db: float  # SINR at 50 % packet error rate
    candidate: np.ndarray  # (N, N) bool: in radio range at p_max
    nlos_db: np.ndarray  # (N, N) obstacle loss on each pair
    routes: tuple[tuple[tuple[int, ...], ...], ...]  # per session, candidate routes
    combos: tuple[RouteCombo, ...] = field(repr=False)

    def snr_db(self, tx: int, rx: int) -> float:
        return _db(float(self.gain[tx, rx]) * float(self.p_max_w[tx]) / self.noise_w)

    def min_hop_combo(self) -> RouteCombo | None:
        """The combo of each session's fewest-hop route (ties: the strongest weakest link); None when
        some session has no candidate route."""
        return self.combos[0] if self.combos else None

    def name(self, i: int) -> str:
        return self.scenario.node_ids[i]

    def table(self) -> str:
        """A Markdown report: candidate links, direct links and the co-channel sets of each combo."""
        sc = self.scenario
        lines = [f"## Calibration of {sc.name} (seed {self.seed})", "",
                 f"noise + background {_db(self.noise_w * 1e3):.1f} dBm; decoding threshold (10 % PER) "
                 f"{self.threshold_db:.1f} dB, 50 % PER {self.useless_db:.1f} dB; K = {sc.channel.num_channels} "
                 f"sub-bands, MAC {sc.channel.mac}", "",
                 "| session | direct link SNR at p_max (dB) | candidate routes |", "|---|---|---|"]
        src, dst = sc.session_endpoints()
        for s, sess in enumerate(sc.sessions):
            lines.append(f"| {sess.id} | {self.snr_db(int(src[s]), int(dst[s])):.1f} | {len(self.routes[s])} |")
        lines += ["", "| link | SNR at p_max (dB) | NLOS loss (dB) |", "|---|---|---|"]
        for i, k in zip(*np.nonzero(self.candidate), strict=True):
            lines.append(f"| {self.name(i)}→{self.name(k)} | {self.snr_db(int(i), int(k)):.1f} | "
                         f"{float(self.nlos_db[i, k]):.1f} |")
        lines += ["", "| routes | sub-bands | co-channel set | 1/ρ(F̂) (dB) | best SINR, power box (dB) | "
                  "SIR at all-p_max (dB) | SINR at all-p_max (dB) | I/N at p_max (dB) |",
                  "|---|---|---|---|---|---|---|---|"]
        for combo in self.combos:
            route = " ; ".join("→".join(self.name(i) for i in p) for p in combo.paths)
            bands = ",".join(f"{self.name(i)}:{int(combo.sub_band[i])}" for p in combo.paths for i in p[:-1])
            for st in combo.sets:
                links = " ".join(f"{self.name(a)}→{self.name(b)}" for a, b in st.links)
                lines.append(f"| {route} | {bands} | {links} | {st.best_common_sir_db:.1f} | "
                             f"{st.best_common_sinr_db:.1f} | "
                             f"{st.min_sir_at_pmax_db:.1f} | {st.min_sinr_at_pmax_db:.1f} | "
                             f"{st.max_i_over_n_db:.1f} |")
        return "\n".join(lines)


def calibrate(
    scenario: Scenario,
    seed: int = 0,
    *,
    positions_m: np.ndarray | None = None,
    max_hops: int = DEFAULT_MAX_HOPS,
    max_routes: int = DEFAULT_MAX_ROUTES,
) -> Calibration:
    """Calibrate ``scenario`` at its start positions (or ``positions_m``) with seed ``seed``'s shadowing."""
    sc = scenario
    pos = sc.initial_positions_m() if positions_m is None else np.asarray(positions_m, dtype=float)
    gain, nlos = _gains(sc, seed, pos)
    noise = float(effective_noise_w(sc.channel))
    p_max = dbm_to_w(sc.power_limits_dbm()[1])
    candidate = in_radio_range(gain, p_max, noise)
    threshold = _db(float(sinr_for_packet_error_rate(0.1, sc.channel)))
    useless = _db(float(sinr_for_packet_error_rate(0.5, sc.channel)))
    src, dst = sc.session_endpoints()
    routes = tuple(
        _candidate_routes(candidate, gain, int(src[s]), int(dst[s]), max_hops, max_routes)
        for s in range(len(sc.sessions))
    )
    combos = [
        _combo(sc, paths, gain, p_max, noise, src, dst)
        for paths in itertools.product(*routes)
    ]
    combos.sort(key=lambda c: (c.hops, -c.min_sinr_at_pmax_db))
    return Calibration(
        scenario=sc, seed=seed, positions_m=pos, gain=gain, noise_w=noise, p_max_w=p_max,
        threshold_db=threshold, useless_db=useless, candidate=candidate, nlos_db=nlos,
        routes=routes, combos=tuple(combos),
    )


def _gains(sc: Scenario, seed: int, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The env's deterministic gains for ``seed`` (same seed derivation as `SwarmWorld.reset`), and
    the obstacle loss per pair."""
    radio_seq = np.random.SeedSequence(seed).spawn(4)[1]
    mins, maxs, loss = sc.obstacle_arrays()
    with RadioModel(sc.channel, mins, maxs, loss, num_threads=1) as radio:
        radio.reset(sc.num_nodes, np.random.default_rng(radio_seq))
        gain = np.array(radio.gain(pos), dtype=np.float64)
    if len(loss):
        clear = sc.with_changes(obstacles=())
        with RadioModel(clear.channel, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), num_threads=1) as radio:
            radio.reset(sc.num_nodes, np.random.default_rng(radio_seq))
            free = np.array(radio.gain(pos), dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            nlos = np.where(gain > 0, 10.0 * np.log10(np.where(gain > 0, free / gain, 1.0)), 0.0)
        np.fill_diagonal(nlos, 0.0)
        nlos = np.round(nlos, 6)
    else:
        nlos = np.zeros_like(gain)
    return gain, nlos


def _candidate_routes(
    candidate: np.ndarray, gain: np.ndarray, src: int, dst: int, max_hops: int, max_routes: int
) -> tuple[tuple[int, ...], ...]:
    """Loop-free paths over candidate links with at most ``max_hops`` hops, fewest hops first, then
    the strongest weakest link; the first ``max_routes``."""
    found: list[tuple[int, ...]] = []
    stack: list[tuple[int, ...]] = [(src,)]
    while stack:
        path = stack.pop()
        here = path[-1]
        if here == dst:
            found.append(path)
            continue
        if len(path) - 1 >= max_hops:
            continue
        for nxt in np.flatnonzero(candidate[here]):
            nxt = int(nxt)
            if nxt not in path:
                stack.append((*path, nxt))
    found.sort(key=lambda p: (len(p), -min(float(gain[a, b]) for a, b in itertools.pairwise(p))))
    return tuple(found[:max_routes])


def _table_of(paths: Sequence[tuple[int, ...]], n: int) -> np.ndarray:
    table = np.full((len(paths), n), -1, dtype=np.int64)
    for s, p in enumerate(paths):
        for a, b in itertools.pairwise(p):
            table[s, a] = b
    return table


def _combo(sc: Scenario, paths: tuple[tuple[int, ...], ...], gain: np.ndarray, p_max: np.ndarray,
           noise: float, src: np.ndarray, dst: np.ndarray) -> RouteCombo:
    p_min = dbm_to_w(sc.power_limits_dbm()[0])
    table = _table_of(paths, sc.num_nodes)
    band = assign_sub_bands(table, src, dst, sc.channel.num_channels, pinned=sc.pinned_sub_bands())
    links = sorted({(a, b) for p in paths for a, b in itertools.pairwise(p)})
    by_band: dict[int, dict[int, list[tuple[int, int]]]] = {}
    for a, b in links:
        by_band.setdefault(int(band[a]), {}).setdefault(a, []).append((a, b))
    sets = []
    sinr_of: dict[tuple[int, int], float] = {}
    i_over_n: dict[tuple[int, int], float] = {}
    for c in sorted(by_band):
        # a relay's out-links on this band are taken one at a time
        for choice in itertools.product(*by_band[c].values()):
            st = co_channel_set(c, choice, gain, p_max, noise, p_min)
            sets.append(st)
            for link, sinr_db, ion_db in zip(choice, *_per_link(choice, gain, p_max, noise), strict=True):
                sinr_of[link] = min(sinr_of.get(link, math.inf), sinr_db)
                i_over_n[link] = max(i_over_n.get(link, -math.inf), ion_db)
    return RouteCombo(paths=paths, sub_band=band, sets=tuple(sets), link_sinr_at_pmax_db=sinr_of,
                      link_i_over_n_db=i_over_n)


def _coupling(links: Sequence[tuple[int, int]], gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(g, F): direct gains and co-channel cross gains F[l, m] = G[tx_m, rx_l] (0 where tx_m is rx_l:
    a node never interferes with its own reception)."""
    tx = np.array([a for a, _ in links])
    rx = np.array([b for _, b in links])
    f = gain[tx[None, :], rx[:, None]].copy()
    f[(tx[None, :] == rx[:, None]) | (tx[None, :] == tx[:, None])] = 0.0
    return gain[tx, rx], f


def _per_link(links: Sequence[tuple[int, int]], gain: np.ndarray, p_max: np.ndarray,
              noise: float) -> tuple[list[float], list[float]]:
    g, f = _coupling(links, gain)
    p = p_max[np.array([a for a, _ in links])]
    interference = f @ p
    sinr = [_db(float(g[j] * p[j] / (noise + interference[j]))) for j in range(len(links))]
    ion = [_db(float(interference[j] / noise)) for j in range(len(links))]
    return sinr, ion


def best_common_sir_db(direct_gain: np.ndarray, cross_gain: np.ndarray) -> float:
    """1/ρ(F̂) in dB with F̂ = diag(1/g)·F: the largest SIR all links reach at once (Foschini–Miljanic)."""
    f_hat = np.asarray(cross_gain, dtype=float) / np.asarray(direct_gain, dtype=float)[:, None]
    rho = float(np.max(np.abs(np.linalg.eigvals(f_hat)))) if f_hat.size else 0.0
    return math.inf if rho <= 0 else -10.0 * math.log10(rho)


def best_common_sinr_db(direct_gain: np.ndarray, cross_gain: np.ndarray, noise_w: float, p_min_w: np.ndarray,
                        p_max_w: np.ndarray, iterations: int = 500) -> float:
    """The best common SINR of a link set within the power boxes (what power control can reach).

    Max-min SINR under per-node power limits is a nonlinear Perron–Frobenius problem: iterate
    T(p) = (F·p + N)/g scaled so that max_l p_l/p_max,l = 1; the scale converges to 1/γ*. The value
    returned is the worst SINR at the final powers clipped to [p_min, p_max] (a feasible point, equal
    to γ* unless a power floor binds).
    """
    g = np.asarray(direct_gain, dtype=float)
    f = np.asarray(cross_gain, dtype=float)
    lo, hi = np.asarray(p_min_w, dtype=float), np.asarray(p_max_w, dtype=float)
    p = hi.copy()
    for _ in range(iterations):
        t = (f @ p + noise_w) / g
        nxt = t / np.max(t / hi)
        done = np.allclose(nxt, p, rtol=1e-10, atol=0.0)
        p = nxt
        if done:
            break
    p = np.clip(p, lo, hi)
    return _db(float(np.min(g * p / (noise_w + f @ p))))


def co_channel_set(sub_band: int, links: Sequence[tuple[int, int]], gain: np.ndarray, p_max: np.ndarray,
                   noise: float, p_min: np.ndarray | None = None) -> CoChannelSet:
    """The figures of one co-channel link set."""
    g, f = _coupling(links, gain)
    p = p_max[np.array([a for a, _ in links])]
    interference = f @ p
    with np.errstate(divide="ignore"):
        sir = np.where(interference > 0, g * p / np.maximum(interference, 1e-300), np.inf)
    sinr, ion = _per_link(links, gain, p_max, noise)
    low = np.zeros(len(links)) if p_min is None else p_min[np.array([a for a, _ in links])]
    return CoChannelSet(
        sub_band=sub_band, links=tuple(links), best_common_sir_db=best_common_sir_db(g, f),
        best_common_sinr_db=best_common_sinr_db(g, f, noise, low, p),
        min_sir_at_pmax_db=_db(float(np.min(sir))),
        min_sinr_at_pmax_db=min(sinr), max_i_over_n_db=max(ion),
    )


# --- criteria ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Criterion:
    name: str
    holds: bool
    detail: str


def check_criteria(cal: Calibration, names: Sequence[str] | None = None) -> list[Criterion]:
    """Check the criteria ``names`` (default: the scenario's entry in ``CRITERIA``) on ``cal``."""
    wanted = CRITERIA.get(cal.scenario.name, ("multi_hop",)) if names is None else tuple(names)
    out = []
    for name in wanted:
        check = _CHECKS.get(name)
        if check is None:
            raise ValueError(f"criterion: got {name!r}; allowed: {', '.join(sorted(_CHECKS))}")
        if not cal.combos and name != "multi_hop":
            out.append(Criterion(name, False, "some session has no candidate route"))
        else:
            out.append(check(cal))
    return out


def _multi_hop(cal: Calibration) -> Criterion:
    src, dst = cal.scenario.session_endpoints()
    snrs = [cal.snr_db(int(a), int(b)) for a, b in zip(src, dst, strict=True)]
    ok = all(x < cal.useless_db for x in snrs) and all(cal.routes)
    detail = ", ".join(f"{s.id} direct {x:.1f} dB" for s, x in zip(cal.scenario.sessions, snrs, strict=True))
    return Criterion("multi_hop", ok, f"{detail} (< {cal.useless_db:.1f} dB, 50 % PER); "
                     f"candidate routes {[len(r) for r in cal.routes]}")


def _route_cost(combo: RouteCombo, path: tuple[int, ...]) -> float:
    return max(combo.link_i_over_n_db[(a, b)] for a, b in itertools.pairwise(path))


def _route_choice(cal: Calibration) -> Criterion:
    """Each session has ≥ 2 candidate routes whose interference cost (the worst link's I/N at p_max,
    the other session on its fewest-hop route) differs by ≥ ROUTE_COST_SPREAD_DB."""
    base = cal.min_hop_combo().paths
    spreads = []
    for s, routes in enumerate(cal.routes):
        costs = []
        for r in routes:
            paths = tuple(r if t == s else base[t] for t in range(len(base)))
            combo = next((c for c in cal.combos if c.paths == paths), None)
            if combo is not None:
                costs.append(_route_cost(combo, r))
        spreads.append(max(costs) - min(costs) if len(costs) >= 2 else 0.0)
    ok = all(len(r) >= 2 for r in cal.routes) and all(sp >= ROUTE_COST_SPREAD_DB for sp in spreads)
    return Criterion("route_choice", ok, "interference-cost spread per session (dB): "
                     + ", ".join(f"{sp:.1f}" for sp in spreads))


def _nlos_route(cal: Calibration) -> Criterion:
    """Some session's fewest-hop candidate routes include one with a link through an obstacle."""
    found = []
    for s, routes in enumerate(cal.routes):
        fewest = min(len(r) for r in routes)
        for r in routes:
            if len(r) == fewest:
                worst = max(float(cal.nlos_db[a, b]) for a, b in itertools.pairwise(r))
                if worst > 0:
                    found.append(f"{cal.scenario.sessions[s].id}: {'→'.join(cal.name(i) for i in r)} "
                                 f"(+{worst:.0f} dB)")
    return Criterion("nlos_route", bool(found), "; ".join(found) or "no short route crosses an obstacle")


def _power_control(cal: Calibration) -> Criterion:
    """On the fewest-hop routes every co-channel set has 1/ρ(F̂) above the threshold while all-p_max
    leaves some link below it, and the interference at p_max is ≥ 10 dB over noise."""
    combo = cal.min_hop_combo()
    rho_ok = combo.best_common_sinr_db > cal.threshold_db
    pmax_bad = combo.min_sinr_at_pmax_db < cal.threshold_db
    i_n = max(combo.link_i_over_n_db.values())
    ok = rho_ok and pmax_bad and i_n >= INTERFERENCE_LIMITED_DB
    holds = sum(1 for c in cal.combos if c.best_common_sinr_db > cal.threshold_db > c.min_sinr_at_pmax_db)
    return Criterion("power_control", ok,
                     f"fewest-hop routes: 1/ρ {combo.best_common_sir_db:.1f} dB, best common SINR in the power "
                     f"box {combo.best_common_sinr_db:.1f} dB, worst SINR at p_max "
                     f"{combo.min_sinr_at_pmax_db:.1f} dB (threshold {cal.threshold_db:.1f}), max I/N {i_n:.1f} dB; "
                     f"{holds} of {len(cal.combos)} route pairs in the power-control regime")


def _shared_relay(cal: Calibration) -> Criterion:
    """One relay lies on every candidate route of every session (it carries both chains)."""
    common = set.intersection(*[set(r[1:-1]) for routes in cal.routes for r in routes]) if all(cal.routes) else set()
    names = sorted(cal.name(i) for i in common)
    return Criterion("shared_relay", bool(common), f"on every candidate route: {names or 'none'}")


def spread_layout(sc: Scenario, paths: Sequence[tuple[int, ...]]) -> np.ndarray:
    """Free relays moved to even spacing on their session's source→destination segment (paths give
    which relays each session uses), other nodes where they start."""
    pos = sc.initial_positions_m()
    movable = np.array([nd.movable for nd in sc.nodes])
    for p in paths:
        a, b = pos[p[0]], pos[p[-1]]
        inner = p[1:-1]
        for j, node in enumerate(inner, start=1):
            if movable[node]:
                pos[node] = a + (b - a) * j / (len(inner) + 1)
    return pos


def _motion(cal: Calibration) -> Criterion:
    """At the start no power vector decodes every link of the fewest-hop routes (1/ρ(F̂) below the
    threshold); with the free relays spread evenly along their sessions' segments some power vector
    does, and the worst link's SINR at p_max rises by at least ROUTE_COST_SPREAD_DB."""
    combo = cal.min_hop_combo()
    spread = calibrate(cal.scenario, cal.seed, positions_m=spread_layout(cal.scenario, combo.paths))
    moved = next((c for c in spread.combos if c.paths == combo.paths), None)
    start_bad = combo.best_common_sinr_db < cal.threshold_db
    moved_ok = moved is not None and moved.best_common_sinr_db >= cal.threshold_db and (
        moved.min_sinr_at_pmax_db >= combo.min_sinr_at_pmax_db + ROUTE_COST_SPREAD_DB)
    after = "routes out of range" if moved is None else (
        f"{moved.best_common_sinr_db:.1f} dB / {moved.min_sinr_at_pmax_db:.1f} dB")
    return Criterion("motion", start_bad and moved_ok,
                     f"fewest-hop routes, best common SINR in the power box / worst SINR at p_max: "
                     f"{combo.best_common_sinr_db:.1f} dB / "
                     f"{combo.min_sinr_at_pmax_db:.1f} dB at the start, {after} with relays spread "
                     f"(threshold {cal.threshold_db:.1f})")


_CHECKS = {
    "multi_hop": _multi_hop,
    "route_choice": _route_choice,
    "nlos_route": _nlos_route,
    "power_control": _power_control,
    "shared_relay": _shared_relay,
    "motion": _motion,
}


def main(argv: Sequence[str] | None = None) -> int:
    from swarm_env import scenarios

    parser = argparse.ArgumentParser(prog="python -m swarm_env.scenarios.calibration",
                                     description="Print a scenario's calibration table and criteria.")
    parser.add_argument("scenarios", nargs="*", default=list(CRITERIA), help="registered names (default: the paper's)")
    parser.add_argument("--seed", type=int, default=0, help="shadowing draw (default 0)")
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed: got {args.seed}; allowed: an integer >= 0")
    unknown = [s for s in args.scenarios if s not in scenarios.names()]
    if unknown:
        parser.error(f"scenario: got {unknown[0]!r}; allowed: {', '.join(scenarios.names())}")
    failed = 0
    for name in args.scenarios:
        cal = calibrate(scenarios.get(name), args.seed)
        print(cal.table())
        print()
        for crit in check_criteria(cal):
            failed += not crit.holds
            print(f"- {crit.name}: {'holds' if crit.holds else 'FAILS'} — {crit.detail}")
        print()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
