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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm_env.network.channels import scenario_sub_bands
from swarm_env.network.rate_region import best_rates
from swarm_env.network.routing import paths_next_hop
from swarm_env.radio.collisions import route_link_goodput
from swarm_env.radio.gmsk import sinr_for_packet_error_rate
from swarm_env.radio.model import RadioModel
from swarm_env.radio.noise import noise_w as effective_noise_w
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.range import in_radio_range
from swarm_env.radio.sinr import link_coupling_matrix
from swarm_env.scenario import Scenario
from swarm_env.units import dbm_to_w

_ONE_BAND = ChannelParams()  # a co-channel set's links share one sub-band (ζ = 1 among them)
DEFAULT_MAX_HOPS = 5
DEFAULT_MAX_ROUTES = 12  # candidate routes kept per session (fewest hops first, then strongest link)
POWER_CONTROL_GAIN = 0.2  # power control must raise the best geometric-mean rate by at least this
INTERFERENCE_LIMITED_DB = 10.0  # "I ≫ N": the interference at p_max at least this far above noise
ROUTE_COST_SPREAD_DB = 3.0  # two routes "differ in interference cost" by at least this much

# what each registered scenario tests (MATH.md §5), as criteria names checked by check_criteria
CRITERIA: dict[str, tuple[str, ...]] = {
    "toy_fdm": ("multi_hop", "route_choice"),
    "s1_fdm": ("multi_hop", "route_choice"),
    "s2_fdm": ("multi_hop", "route_choice", "nlos_route"),
    "s3_fdm": ("multi_hop", "power_control"),
    "s4_fdm": ("multi_hop", "shared_relay"),
    "s5_fdm": ("multi_hop", "motion"),
    "s6_fdm": ("multi_hop", "motion"),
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
    # Σ ln(r / 1 kbit/s) with each band's max-min (Foschini–Miljanic) powers, GMSK goodputs and the
    # best rates one time-shared radio per node allows: a value this route pair certainly reaches
    utility: float = -math.inf
    utility_at_pmax: float = -math.inf  # the same with every transmitter at p_max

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
    seed: int | None  # None: the mean gains (no shadowing)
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
        drawn = "mean gains, no shadowing" if self.seed is None else f"seed {self.seed}'s shadowing"
        lines = [f"## Calibration of {sc.name} ({drawn})", "",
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
    seed: int | None = None,
    *,
    positions_m: np.ndarray | None = None,
    max_hops: int = DEFAULT_MAX_HOPS,
    max_routes: int = DEFAULT_MAX_ROUTES,
) -> Calibration:
    """Calibrate ``scenario`` at its start positions (or ``positions_m``): with seed ``seed``'s shadowing
    draw, or the designed geometry's mean gains (no shadowing) for ``seed=None``."""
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
        candidate_routes(candidate, gain, int(src[s]), int(dst[s]), max_hops, max_routes)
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


def _gains(sc: Scenario, seed: int | None, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The env's deterministic gains for ``seed`` (same seed derivation as `SwarmWorld.reset`; None:
    no shadowing), and the obstacle loss per pair."""
    if seed is None:
        sc = sc.with_changes(channel=ChannelParams(**{**sc.channel.to_dict(), "shadowing_sigma_db": 0.0}))
    radio_seq = np.random.SeedSequence(0 if seed is None else seed).spawn(4)[1]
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


def candidate_routes(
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


def _combo(sc: Scenario, paths: tuple[tuple[int, ...], ...], gain: np.ndarray, p_max: np.ndarray,
           noise: float, src: np.ndarray, dst: np.ndarray) -> RouteCombo:
    p_min = dbm_to_w(sc.power_limits_dbm()[0])
    band = scenario_sub_bands(sc, paths_next_hop(paths, sc.num_nodes))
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
    utility = _utility(sc, paths, links, band, gain, p_min, p_max, noise, max_min=True)
    at_pmax = _utility(sc, paths, links, band, gain, p_min, p_max, noise, max_min=False)
    return RouteCombo(paths=paths, sub_band=band, sets=tuple(sets), link_sinr_at_pmax_db=sinr_of,
                      link_i_over_n_db=i_over_n, utility=utility, utility_at_pmax=at_pmax)


def _utility(sc: Scenario, paths, links, band, gain, p_min, p_max, noise, *, max_min: bool) -> float:
    """Σ ln(r/1 kbit/s) of the best rates for the goodputs at each band's max-min powers (or p_max)."""
    first_link: dict[int, tuple[int, int]] = {}
    for a, b in links:
        first_link.setdefault(a, (a, b))
    power = np.array(p_max, dtype=float)
    for c in sorted({int(band[a]) for a in first_link}) if max_min else ():
        chosen = [first_link[a] for a in first_link if int(band[a]) == c]
        g, f = _coupling(chosen, gain)
        tx = np.array([a for a, _ in chosen])
        power[tx] = max_min_powers(g, f, noise, p_min[tx], p_max[tx])
    on = np.zeros(sc.num_nodes)
    on[list(first_link)] = 1.0
    goodput = route_link_goodput(sc.channel, gain, power, on, band, links, noise)
    lo = np.array([x.min_rate_bps for x in sc.sessions])
    hi = np.array([x.max_rate_bps for x in sc.sessions])
    return best_rates(paths, goodput, lo, hi, "log_rate")[0]


def _coupling(links: Sequence[tuple[int, int]], gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(g, F): direct gains and co-channel cross gains F[l, m] = G[tx_m, rx_l] (0 where tx_m is rx_l:
    a node never interferes with its own reception)."""
    tx = np.array([a for a, _ in links])
    rx = np.array([b for _, b in links])
    return link_coupling_matrix(gain, tx, rx, np.zeros(len(links), dtype=np.intp), _ONE_BAND)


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
    p = max_min_powers(g, f, noise_w, p_min_w, p_max_w, iterations)
    return _db(float(np.min(g * p / (noise_w + f @ p))))


def max_min_powers(direct_gain: np.ndarray, cross_gain: np.ndarray, noise_w: float, p_min_w: np.ndarray,
                   p_max_w: np.ndarray, iterations: int = 500) -> np.ndarray:
    """The powers of :func:`best_common_sinr_db`'s fixed point, clipped to the boxes."""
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
    return np.clip(p, lo, hi)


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


def criteria_names(scenario: Scenario) -> tuple[str, ...]:
    """The criteria ``scenario`` states it meets: its entry in ``CRITERIA``, else ("multi_hop",)."""
    return CRITERIA.get(scenario.name, ("multi_hop",))


def check_criteria(cal: Calibration, names: Sequence[str] | None = None) -> list[Criterion]:
    """Check the criteria ``names`` (default: `criteria_names` of the scenario) on ``cal``."""
    wanted = criteria_names(cal.scenario) if names is None else tuple(names)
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
    """Power control pays on the best routes: the best route pair with each band's max-min powers
    carries a geometric-mean rate at least POWER_CONTROL_GAIN above the best route pair at all-p_max
    (one time-shared radio per node in both), and that pair is interference-limited (I/N at p_max ≥
    INTERFERENCE_LIMITED_DB). Several route pairs can tie at the best utility (a shared relay's
    time share caps them all alike); the most interference-limited of them is the one examined."""
    top = max(c.utility for c in cal.combos)
    tied = [c for c in cal.combos if c.utility >= top - 1e-9] if math.isfinite(top) else list(cal.combos)
    powered = max(tied, key=lambda c: max(c.link_i_over_n_db.values()))
    flat = max(cal.combos, key=lambda c: c.utility_at_pmax)
    sessions = len(cal.scenario.sessions)
    if math.isfinite(powered.utility):
        gain = math.exp((powered.utility - flat.utility_at_pmax) / sessions) - 1.0 if math.isfinite(
            flat.utility_at_pmax) else math.inf
    else:
        gain = -1.0
    i_n = max(powered.link_i_over_n_db.values())
    ok = gain >= POWER_CONTROL_GAIN and i_n >= INTERFERENCE_LIMITED_DB
    return Criterion("power_control", ok,
                     f"best route pair with power control: Σ ln(r/1 kbit/s) {powered.utility:.2f} (common SINR in the "
                     f"power box {powered.best_common_sinr_db:.1f} dB, max I/N {i_n:.1f} dB); best at all-p_max "
                     f"{flat.utility_at_pmax:.2f}; geometric-mean rate {gain:+.0%} (needs {POWER_CONTROL_GAIN:+.0%})")


def _shared_relay(cal: Calibration) -> Criterion:
    """One relay lies on every candidate route of every session (it carries both chains)."""
    common = set.intersection(*[set(r[1:-1]) for routes in cal.routes for r in routes]) if all(cal.routes) else set()
    names = sorted(cal.name(i) for i in common)
    return Criterion("shared_relay", bool(common), f"on every candidate route: {names or 'none'}")


MOTION_LAYOUTS = 200  # random relay layouts tried by the motion criterion (plus the straight spread)
MOTION_GAIN_DB = 3.0  # motion must be able to raise the routes' best common SINR by at least this


def spread_layout(sc: Scenario, paths: Sequence[tuple[int, ...]], positions_m: np.ndarray | None = None) -> np.ndarray:
    """Free relays moved to even spacing on their session's source→destination segment (paths give
    which relays each session uses), other nodes where they start (or at ``positions_m``)."""
    pos = sc.initial_positions_m() if positions_m is None else np.array(positions_m, dtype=float)
    movable = np.array([nd.movable for nd in sc.nodes])
    for p in paths:
        a, b = pos[p[0]], pos[p[-1]]
        inner = p[1:-1]
        for j, node in enumerate(inner, start=1):
            if movable[node]:
                pos[node] = a + (b - a) * j / (len(inner) + 1)
    return pos


def random_layouts(sc: Scenario, count: int, seed: int | None, positions_m: np.ndarray | None = None
                   ) -> list[np.ndarray]:
    """``count`` layouts with the free relays drawn uniformly in the room (1 m from the walls, 1–6 m
    up) and at least the separation apart from every node; the other nodes where they start (or at
    ``positions_m``)."""
    rng = np.random.default_rng([0 if seed is None else seed, 7919])
    lo = np.asarray(sc.bounds.min_m, dtype=float) + 1.0
    hi = np.asarray(sc.bounds.max_m, dtype=float) - 1.0
    lo[2], hi[2] = max(lo[2], 1.0), min(hi[2], 6.0)
    movable = [i for i, nd in enumerate(sc.nodes) if nd.movable]
    layouts = []
    while len(layouts) < count:
        pos = sc.initial_positions_m() if positions_m is None else np.array(positions_m, dtype=float)
        for i in movable:
            for _ in range(100):
                pos[i] = rng.uniform(lo, hi)
                others = np.delete(pos, i, axis=0)
                if np.min(np.linalg.norm(others - pos[i], axis=1)) >= sc.flight.min_separation_m:
                    break
        layouts.append(pos)
    return layouts


def combo_at(cal: Calibration, paths: tuple[tuple[int, ...], ...], positions_m: np.ndarray) -> RouteCombo:
    """The same routes evaluated with the nodes at ``positions_m`` (same seed's shadowing)."""
    sc = cal.scenario
    gain, _ = _gains(sc, cal.seed, np.asarray(positions_m, dtype=float))
    src, dst = sc.session_endpoints()
    return _combo(sc, paths, gain, cal.p_max_w, cal.noise_w, src, dst)


def best_routes_utility(cal: Calibration) -> float:
    """The best route pair's Σ ln(r / 1 kbit/s) at max-min powers (``RouteCombo.utility``)."""
    return max((c.utility for c in cal.combos), default=-math.inf)


def _motion(cal: Calibration) -> Criterion:
    """The relays start where no power vector decodes every link of the fewest-hop routes (best common
    SINR in the power box below the threshold), and some reachable relay layout — the straight spread
    of those routes or one of MOTION_LAYOUTS random ones — raises that figure for the same routes by at
    least MOTION_GAIN_DB. The detail also gives the best route pair's Σ ln r at the start and there."""
    combo = cal.min_hop_combo()
    layouts = [spread_layout(cal.scenario, combo.paths), *random_layouts(cal.scenario, MOTION_LAYOUTS, cal.seed)]
    moved = [combo_at(cal, combo.paths, pos) for pos in layouts]
    best = max(moved, key=lambda c: c.best_common_sinr_db)
    start = combo.best_common_sinr_db
    ok = start < cal.threshold_db and best.best_common_sinr_db >= start + MOTION_GAIN_DB
    return Criterion("motion", ok,
                     f"fewest-hop routes' best common SINR in the power box: {start:.1f} dB at the start, "
                     f"{best.best_common_sinr_db:.1f} dB at the best of {len(layouts)} relay layouts (needs "
                     f"+{MOTION_GAIN_DB:.0f} dB; threshold {cal.threshold_db:.1f}); their Σ ln(r/1 kbit/s) at "
                     f"max-min powers {combo.utility:.2f} -> {best.utility:.2f}; best route pair at the start "
                     f"{best_routes_utility(cal):.2f}")


_CHECKS = {
    "multi_hop": _multi_hop,
    "route_choice": _route_choice,
    "nlos_route": _nlos_route,
    "power_control": _power_control,
    "shared_relay": _shared_relay,
    "motion": _motion,
}


def criteria_by_seed(scenario: Scenario, seeds: Iterable[int]) -> dict[int, list[Criterion]]:
    """The criteria on each of the shadowing draws ``seeds`` (in a room without shadowing every draw
    is the mean geometry, calibrated once)."""
    seeds = list(seeds)
    if scenario.channel.shadowing_sigma_db == 0:
        mean = check_criteria(calibrate(scenario, None)) if seeds else []
        return {seed: mean for seed in seeds}
    return {seed: check_criteria(calibrate(scenario, seed)) for seed in seeds}


def seed_counts(scenario: Scenario, seeds: int | Iterable[int]) -> dict[str, int]:
    """How many of the shadowing draws 0..seeds-1 (or the draws ``seeds`` names) meet each criterion
    (the same for every draw in a room without shadowing)."""
    drawn = range(seeds) if isinstance(seeds, int) else seeds
    counts: dict[str, int] = {}
    for criteria in criteria_by_seed(scenario, drawn).values():
        for c in criteria:
            counts[c.name] = counts.get(c.name, 0) + int(c.holds)
    return counts


def main(argv: Sequence[str] | None = None) -> int:
    from swarm_env import scenarios

    parser = argparse.ArgumentParser(prog="python -m swarm_env.scenarios.calibration",
                                     description="Print a scenario's calibration table and criteria.")
    parser.add_argument("scenarios", nargs="*", default=list(CRITERIA), help="registered names (default: the paper's)")
    parser.add_argument("--seed", type=int, default=None,
                        help="a shadowing draw (default: the designed geometry's mean gains)")
    parser.add_argument("--seeds", type=int, default=10, help="also count the criteria over seeds 0..N-1 (default 10)")
    args = parser.parse_args(argv)
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed: got {args.seed}; allowed: an integer >= 0")
    if args.seeds < 0:
        parser.error(f"--seeds: got {args.seeds}; allowed: an integer >= 0")
    unknown = [s for s in args.scenarios if s not in scenarios.names()]
    if unknown:
        parser.error(f"scenario: got {unknown[0]!r}; allowed: {', '.join(scenarios.names())}")
    failed = 0
    for name in args.scenarios:
        sc = scenarios.get(name)
        cal = calibrate(sc, args.seed)
        print(cal.table())
        print()
        per_seed = seed_counts(sc, args.seeds) if args.seeds else {}
        for crit in check_criteria(cal):
            failed += not crit.holds
            drawn = (f" [holds on {per_seed[crit.name]} of {args.seeds} shadowing draws]"
                     if crit.name in per_seed else "")
            print(f"- {crit.name}: {'holds' if crit.holds else 'FAILS'} — {crit.detail}{drawn}")
        print()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
