"""The keyword library installed at every node (paper §II-C3): what each template keyword resolves to.

A template program is node-independent; at a node each keyword is replaced by

* ``variable``  — a value the node's solver computes (``opt_var.*``),
* ``register``  — a value read from the node's register plane: hardware/configuration (``HW.*``,
  LUT_L0/L1), physical-layer measurements (``MSR.*``) or the network tables (``NET.*``, LUT_L3/L4),
* ``message``   — a value last received from a neighbor over the message channel (``MSG.*``).

Indices in the template are written relative to the node: ``self`` is the node itself, ``k`` a
next hop (a receiver the node transmits to), ``j`` another node (a transmitter the node hears).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Keyword:
    name: str
    kind: str  # "variable" | "register" | "message"
    symbol: str  # the NCP symbol it stands for
    layer: str | None
    resolves_to: str


KEYWORDS: dict[str, Keyword] = {
    kw.name: kw
    for kw in (
        Keyword("opt_var.phy", "variable", "p[self]", "physical", "the node's transmit power p_i (W), solved for"),
        Keyword("opt_var.net.nextHop.isRouteActive", "variable", "x[self,k]", "network",
                "next-hop indicator x_ik for each k in NET.candidates, solved for"),
        Keyword("opt_var.loc", "variable", "pi[self]", "motion", "the node's next location π_i (m), solved for"),
        Keyword("opt_var.rate", "variable", "r[s]", "transport", "source rate r_s of each session the node sources"),
        Keyword("HW.power", "register", "p_t[self]", "physical", "current transmit power (LUT_L1), the iterate p_i^t"),
        Keyword("HW.location", "register", "pi_t[self]", "motion",
                "current location (LUT_L0); the fixed location of a node in hold mode"),
        Keyword("HW.min_snr", "register", "gamma", "physical", "minimum SINR γ set by the directive (linear)"),
        Keyword("HW.p_min", "register", "p_min[self]", "physical", "minimum transmit power (W)"),
        Keyword("HW.p_max", "register", "p_max[self]", "physical", "maximum transmit power (W)"),
        Keyword("HW.bandwidth", "register", "W", "physical", "capacity bandwidth W (Hz)"),
        Keyword("HW.snr_gap", "register", "Gamma", "physical", "SINR gap Γ of the capacity model"),
        Keyword("HW.max_speed", "register", "v_max", "motion", "speed limit (m/s)"),
        Keyword("HW.period", "register", "Delta_t", "motion", "control period Δt (s)"),
        Keyword("HW.min_separation", "register", "d_safe", "motion", "minimum separation to any neighbor (m)"),
        Keyword("HW.min_altitude", "register", "h_min", "motion", "minimum altitude (m)"),
        Keyword("HW.max_altitude", "register", "h_max", "motion", "maximum altitude (m)"),
        Keyword("HW.geofence_min", "register", "f_min", "motion", "geofence lower corner (m)"),
        Keyword("HW.geofence_max", "register", "f_max", "motion", "geofence upper corner (m)"),
        Keyword("HW.step", "register", "alpha", None, "dual step α_0 (α(t) = α_0/√t)"),
        Keyword("HW.prox", "register", "tau", None, "proximal weight τ of the sub-problem"),
        Keyword("HW.iteration", "register", "t", None, "iteration counter t"),
        Keyword("MSR.noise", "register", "N", "physical", "measured noise + background interference power N (W)"),
        Keyword("MSR.gain", "register", "G(pi_t[a],pi_t[b])", "physical",
                "measured channel gain G_ab at the current locations"),
        Keyword("MSR.gain_grad", "register", "dG/dpi", "motion",
                "∇ of the gain w.r.t. a location, from the path-loss model: −η G (π_a − π_b)/d²"),
        Keyword("MSR.intf", "register", "Σ_m χ G p_m", "physical",
                "interference measured by the node on a link it receives (its own receiver)"),
        Keyword("MSR.intf_grad", "register", "Σ_m χ p_m ∇_{π_self} G_m,self", "motion",
                "gradient of the interference the node receives w.r.t. its own location (from MSG.power, "
                "MSG.location and the path-loss model)"),
        Keyword("MSR.intf_weight", "register", "chi[i,k,m]", "physical",
                "interference weight ζ of a transmitter on a link (FDM plan; 0 at the link's ends)"),
        Keyword("NET.candidates", "register", "a[self,k]", "network",
                "next-hop candidates: neighbors in range that are one hop closer to the destination"),
        Keyword("NET.destination", "register", "x_t[self,k]=1", "network",
                "the fixed next hop of a node that does not choose (e.g. a relay forwarding to the sink)"),
        Keyword("NET.nextHop", "register", "x_t[self,k]=1", "network",
                "the fixed next hop of a session at a node that does not choose (not the destination)"),
        Keyword("NET.nextHop.isRouteActive", "register", "x_t[self,k]", "network", "current next-hop indicators"),
        Keyword("NET.sessions", "register", "y[s,self]", "network", "sessions routed through the node"),
        Keyword("NET.own_sessions", "register", "o[s,self]", "transport", "sessions the node is the source of"),
        Keyword("NET.rate", "register", "r_t[s]", "transport", "current session rates"),
        Keyword("NET.min_rate", "register", "r_min[s]", "transport", "QoS floor of a session (bit/s)"),
        Keyword("NET.max_rate", "register", "r_max[s]", "transport", "maximum rate of a session (bit/s)"),
        Keyword("NET.path_links", "register", "(j,k): y[q,j] x[j,k] = 1", "network",
                "the links of a session's current route (their μ, received hop by hop, sum to the path price)"),
        Keyword("NET.neighbors", "register", "k: a[self,k] or k hears self", "network", "nodes within radio range"),
        Keyword("MSG.lambda", "message", "lambda[i,k]", None,
                "price of the SINR constraint of link (i,k), computed and sent by its receiver k"),
        Keyword("MSG.mu", "message", "mu[i,k]", None,
                "price of the capacity constraint of link (i,k), computed and sent by its receiver k"),
        Keyword("MSG.intf", "message", "Σ_m χ G p_m at k", "physical",
                "interference measured by receiver k on link (self,k), sent by k"),
        Keyword("MSG.intf_grad", "message", "Σ_m χ p_m ∇G_mk", "motion",
                "gradient of k's received interference w.r.t. k's location, sent by k"),
        Keyword("MSG.power", "message", "p_t[j]", "physical", "a neighbor's current transmit power, sent by it"),
        Keyword("MSG.location", "message", "pi_t[j]", "motion", "a neighbor's current location, sent by it"),
        Keyword("MSG.route", "message", "x_t[j,k]", "network", "a neighbor's current next-hop indicators"),
    )
}


def keyword(name: str) -> Keyword:
    """The library entry for a keyword (a KeyError names the known ones)."""
    base = name.split("[", 1)[0]
    if base not in KEYWORDS:
        raise KeyError(f"unknown keyword {base!r}; known: {sorted(KEYWORDS)}")
    return KEYWORDS[base]
