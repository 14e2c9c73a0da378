"""SwarmControl (SC): each node runs its instance of the compiled control program (MATH.md §4).

At reset the policy compiles the operator's directive (default, `default_directive`:
``max_log_rate`` over the physical, network and transport layers, and motion where a node may fly)
for the scenario, instantiates the node program of its own agent
(``program.instantiate(agent)``) and builds its numerical solver (``.solver()``). Every control
period it

1. builds `NodeInputs` from its own observation and the messages it received
   (`controllers.observation_inputs`: no other state of the network reaches it);
2. runs one iteration of the node program, ``solver.step``. For ``max_log_rate`` that is the
   `decomposition.solvers.log_rate` program:

   * congestion price of link l: on the env (``prices="backlog"``, `BACKLOG_PRICE_OPTIONS`) the
     queueing delay its transmitter measures, Σ Q/Σ f minus the least delay seen — the queue is the
     dual variable of load ≤ c with the true capacity (MAC, collisions and the GMSK cliff included);
     sources set r_s = B/q_s (B = two packets kept queued per session, FAST-TCP style) and grow by
     25 % a period while q_s = 0; transmitters never drop below the power at which an own link's
     interference-free SNR would fall under 13 dB. With ``prices="model"`` (the
     `decomposition.runtime` reference runs) the receiver integrates the modelled excess instead,
     λ_l ← λ_l·exp(a·clip(load_l/c_l − 1, −1, 1)), c_l = W·log2(1 + SINR_l/Γ). Power
     weight ψ_l = λ_l·SINR_l·∂c_l/∂SINR_l; interference price m_l = ψ_l/I_l;
   * transmitter i: p̂_i = Σ_{own l} ψ_l / Σ_{other l} m_l·ζ(c_i, c_l)·G_{i,rx(l)}, relaxed step
     in y = ln p, projected on [p_min, p_max];
   * source of s: q_s = λ_{(i, nh)} + q_nh^s, r_s = clip(1/q_s, r_min, r_max);

3. routing (``network`` layer): price-based Bellman–Ford over the neighbors it hears,
   D_i^s = λ_i^s + min_k [τ_ik + D_k^s], with λ_i^s the congestion price (seconds) of the link
   it sends s on (its queueing delay with backlog prices) and τ_ik = L/ĉ_ik one packet's airtime
   at the capacity of the SINR k feeds back (all interferers on: links that interference
   cripples look long); every node advertises D_i^s (0 at the destination) and its hop count
   h_i^s = 1 + min_k h_k^s over the neighbors it hears. Besides the current next hop only
   neighbors with h_k^s < h_i^s qualify, so routes stay loop-free. A node switches only to a
   route ≥ 10 % shorter, at most every 5 periods, and only in its own phase of that cycle
   (period + node index ≡ 0 mod 5, so
   neighbors do not all jump onto the same relay at once); never where the directive fixes its
   next hop;
4. maps the `NodeSolution` to an env action: ``tx_power_dbm``, ``set_rate = 1`` and
   ``source_rate_bps`` for the sessions whose rate it optimizes, ``next_hop`` (the program's
   choice where it chooses routes, else the observed route) and a position setpoint where the
   program returns one for a node that optimizes its location (``motion`` layer, free nodes
   only), and the message.
5. motion (``motion`` layer, free nodes, when the node program returns no setpoint — the
   ``max_log_rate`` program does not): projected Lagrangian ascent on π_i,

       ∇_{π_i}L = Σ_{l: tx=i} ψ_l·∇ln G_{i,rx(l)} + Σ_{l: rx=i} ψ_l·[∇ln G_{tx(l),i}
                  − Σ_j (ζ·G_{j,i}·p_j/I_l)·∇ln G_{j,i}] − Σ_{l∌i} m_l·ζ·G_{i,rx(l)}·p_i·∇ln G_{i,rx(l)},

   ∇_{π_i} ln G_{i,k} = η(π_k − π_i)/d² (0 inside 1 m). ψ of its own out-links and m_l of the
   links its neighbors receive come from their messages, ψ of its in-links from its own program,
   positions from the messages (else the beacons). It moves toward π_i + 5 m²·∇L/Σψ, at most
   v_max·Δt, projected on the room box shrunk by 1 m at 1–6 m altitude and pushed apart
   (pairwise, in turn) to the separation distance from every neighbor; the step is then halved
   (up to 6 times, else it stays) until the weakest link it serves keeps a predicted full-power
   SNR ≥ min(12.5 dB — 0.1 % packet loss —, its current value), so a relay never flies out of
   its own links;

6. the cross-layer plan (``planning``, `PLANNING_MODES`; "auto" turns it on in the FDM world up to
   `PLAN_MAX_NODES` nodes for a ``max_log_rate`` directive over the mac, physical, network and
   transport layers): every node floods the gains it measures (`controllers.link_state`) and, on
   the epochs' schedule, searches routes, sub-bands, powers and exact rates jointly on that table
   (`controllers.cross_layer_plan`, with relay layouts where the directive has motion). The plan in
   force replaces steps 3–5's next hops, power, band and source rates, and the relays' motion; the
   node program still runs (its prices and messages stay current for the neighbours). A session
   with no candidate route is left out of the plan (starved: no node gives it a next hop). Before
   the first planning round the free relays hold; after it they fly as step 5 says, except to a
   flying plan's target, or while the holding plan in force serves every session on links that
   already carry 95 % of the raw rate.

Messages (one vector per node per period; `decomposition.solvers.base.MessageLayout` then the
route trailer of `controllers.observation_inputs`): position, power, sub-channel, the path price
q_i^s and out price per session, the received power per sub-channel, one slot per incoming link
(tx, c_l, λ_l, ψ_l, m_l, T_l, w_l), then the next hop, the carried rate and the route distance D_i^s per
session, and its hop count to each destination: 5 + 2·S + K + 7·S + 4·S floats (34 on Scenario
3), then, with the plan, the link-state table (N·(N + 4) floats: 96 on Scenario 3). The env's
``message_size`` must hold all of it; `reset` raises with the size to pass to ``parallel_env``.

Static configuration. Compiling needs the scenario (the node table, the sessions, the initial
radio map that defines next-hop candidates and which nodes transmit), which `PolicySpec` does not
carry: pass it as the ``scenario`` option, ``make_policies("swarmcontrol", env,
scenario=env.scenario)``. It is the mission configuration the operator compiles the directive
for, like the spec — never the state of the episode, which the policy reads only from its
observation.

Failures: if the solver raises (or returns a non-finite value) the policy keeps its last power,
rates, routes and message and reports it in `status()`, which `controllers.run_episode` records.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from controllers.base import Action, Observation, PolicySpec, hover_action
from controllers.observation_inputs import ObservationCodec, w_to_dbm
from controllers.plan_schedule import PLAN_MAX_NODES, CrossLayerPlanner
from controllers.sub_bands import BAND_HOLD_STEPS, DECODE_PER, band_values, choose_band
from decomposition.compile import compile_directive
from decomposition.directive import Directive
from decomposition.solvers.base import NodeInputs, NodeSolution
from swarm_env import scenarios as swarm_env_scenarios
from swarm_env.environment.actions import MOTION_POSITION
from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps
from swarm_env.radio.gmsk import sinr_for_packet_error_rate
from swarm_env.scenario import Scenario

DEFAULT_DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "network", "transport"))
# max_log_rate programs on the env price links by their measured backlog (decomposition.solvers.log_rate:
# the queue recursion is the dual update with the true capacity); sources smooth their rate steps.
BACKLOG_PRICE_OPTIONS = {"prices": "backlog", "rate_smoothing": 0.5}
# the FDM world: sources keep 8 packets queued on their path, not 2. With 2 the equilibrium queueing
# delay at a shared relay (0.13 s at 125 kbit/s) is too short for prices that arrive two periods late:
# the rates cycle through 2.5x the capacity and back (toy_fdm, fixed routes: 102 of 125 kbit/s); with 8
# (0.5 s) the loop settles (122.8). Random access keeps 2, which its tests and figures were measured on
FDM_BACKLOG_TARGET_BITS = 8 * 8192.0


def default_directive(scenario: Scenario) -> Directive:
    """``max_log_rate`` over the physical, network and transport layers, plus motion where a node may
    fly and the MAC layer (sub-bands) in the FDM world, where a band is a per-transmitter choice."""
    layers = ("physical", "network", "transport")
    if scenario.channel.mac == "fdm":
        layers = ("mac", *layers)
    if any(node.movable for node in scenario.nodes):
        layers = ("motion", *layers)
    return Directive(objective="max_log_rate", layers=layers)
ROUTE_SWITCH_RATIO = 0.9  # switch only to a route at least 10 % cheaper
ROUTE_HOLD_STEPS = 5  # at most one switch per session every 5 periods
# "turns" (the FDM world's default): discrete choices — next hops and sub-bands — change one node at a
# time, node i at the periods t with (t // TURN_STEPS) mod N = i and t mod TURN_STEPS = 0, so every
# change is measured by the network before the next one ("phases", random access: a node in every
# ROUTE_HOLD_STEPS-th or BAND_HOLD_STEPS-th period, neighbors in different phases)
DISCRETE_SCHEDULES = ("phases", "turns")
# next-hop candidates: "hops", neighbors one hop closer; "distance", also any neighbor whose advertised
# route distance is below this node's own (DUAL's feasibility condition), so longer routes qualify
LOOP_RULES = ("hops", "distance")
# "off": routes, bands and powers by the per-node steps above; "link_state": by the joint plan of
# `controllers.cross_layer_plan` on the flooded gain table once one exists (the FDM world, ≤ 16 nodes);
# "auto": "link_state" where it applies, else "off"
PLANNING_MODES = ("auto", "off", "link_state")
PLAN_LAYERS = ("mac", "physical", "network", "transport")  # what the plan sets
TURN_STEPS = 2
MOTION_GAIN_M2 = 5.0  # step length = gain × |∇L|/Σψ (1/m), capped at v_max·Δt
MOTION_MARGIN_M = 1.0  # free nodes stay in the room box shrunk by 1 m
MOTION_ALTITUDE_M = (1.0, 6.0)
MOTION_LINK_PER = 1e-3  # a served link never moves below the SNR at which it alone would lose 0.1 % of packets


class SwarmControlPolicy:
    """One node's SwarmControl program, fed from its observation only (see the module docstring)."""

    scheme = "swarmcontrol"

    def __init__(self, directive: Directive | None = None, scenario: Scenario | str | None = None,
                 compile_seed: int = 0, discrete_schedule: str | None = None, loop_rule: str = "hops",
                 planning: str = "auto", **solver_options: Any) -> None:
        if planning not in PLANNING_MODES:
            raise ValueError(f"planning: got {planning!r}; allowed: {', '.join(PLANNING_MODES)}")
        self.planning = planning
        if loop_rule not in LOOP_RULES:
            raise ValueError(f"loop_rule: got {loop_rule!r}; allowed: {', '.join(LOOP_RULES)}")
        self.loop_rule = loop_rule
        if discrete_schedule is not None and discrete_schedule not in DISCRETE_SCHEDULES:
            raise ValueError(f"discrete_schedule: got {discrete_schedule!r}; allowed: {', '.join(DISCRETE_SCHEDULES)}")
        self.discrete_schedule = discrete_schedule
        self.directive = directive
        self.scenario = scenario
        self.compile_seed = int(compile_seed)
        self.solver_options = dict(solver_options)
        self._status: dict[str, Any] = {"ok": True, "status": "not reset"}

    # -- configuration ---------------------------------------------------------------------------
    def reset(self, agent: str, spec: PolicySpec) -> None:
        if self.scenario is None:
            raise ValueError(
                f"scenario: got None; allowed: the env's scenario (static configuration to compile the directive "
                f"for): make_policies({self.scheme!r}, env, scenario=env.scenario)")
        self.agent = agent
        self.spec = spec
        if self.directive is None:
            scenario = swarm_env_scenarios.get(self.scenario) if isinstance(self.scenario, str) else self.scenario
            self.directive = default_directive(scenario)
        self._program_for(self.directive)
        self._step = 0
        self._last: Action | None = None
        self._routes: np.ndarray | None = None
        self._failures = 0
        self._last_switch = np.full(spec.num_sessions, 0)
        self._rerouted_at = -1
        self._advertised: np.ndarray | None = None  # D_i^s this node advertised last period
        self._schedule = self.discrete_schedule or ("turns" if spec.channel.mac == "fdm" else "phases")
        self._band: int | None = None  # the sub-band asked for once the MAC step has switched
        self._decode_sinr = float(sinr_for_packet_error_rate(DECODE_PER, spec.channel))
        self._planner = self._make_planner(spec)

    def _make_planner(self, spec: PolicySpec) -> CrossLayerPlanner | None:
        """The cross-layer planner (``planning="link_state"``), its table after the message trailer."""
        mode = self.planning
        fits = self._plan_fits(spec)
        if mode == "auto":
            mode = "link_state" if fits is None else "off"
        if mode == "off":
            return None
        if fits is not None:
            raise ValueError(f"planning: got {self.planning!r} {fits}; allowed: 'off', or 'link_state' in the FDM "
                             f"world (the plan's goodput model) with at most {PLAN_MAX_NODES} nodes (the table "
                             f"floods N·(N + 4) floats), for a max_log_rate directive over the "
                             f"{', '.join(PLAN_LAYERS)} layers with no constraints, held nodes or fixed next hops "
                             "(the plan sets all of them, nothing else)")
        scenario = swarm_env_scenarios.get(self.scenario) if isinstance(self.scenario, str) else self.scenario
        # every node must plan the same way: motion is the directive's, not this node's role
        motion = self.directive.optimizes("motion")
        planner = CrossLayerPlanner(scenario, spec.num_nodes, spec.index, self.codec.required_message_size,
                                    motion=motion)
        if spec.message_size < planner.message_end:
            raise ValueError(f"message_size: got {spec.message_size}; allowed: >= {planner.message_end} for "
                             f"{self.scheme} with planning {self.planning!r} ({self.codec.required_message_size} "
                             f"of the program's message and trailer + {planner.size} of the link-state table)")
        return planner

    def _program_for(self, directive: Directive) -> None:
        """Compile ``directive``, instantiate this node's program and solver, check the message size."""
        spec = self.spec
        program = compile_directive(directive, self.scenario, seed=self.compile_seed)
        if tuple(program.scenario.node_ids) != tuple(spec.node_ids):
            raise ValueError(f"scenario: its nodes {program.scenario.node_ids} are not the env's {spec.node_ids}")
        node = program.instantiate(self.agent)
        options = dict(self.solver_options)
        if directive.objective == "max_log_rate":
            fdm = {"backlog_target_bits": FDM_BACKLOG_TARGET_BITS} if spec.channel.mac == "fdm" else {}
            options = {**BACKLOG_PRICE_OPTIONS, **fdm, **options}
        if options.get("prices") == "model":  # the env stamps no prices into packets: path prices travel
            options.setdefault("dynamics", "relaxed")  # hop by hop, where the relaxed dynamics are stable
        solver = node.solver(**options)
        lo = float(directive.constraint("p_min_dbm", self.agent, spec.p_min_dbm))
        hi = float(directive.constraint("p_max_dbm", self.agent, spec.p_max_dbm))
        # an SINR-target program sees the mean (airtime-weighted) interference of random access; rate
        # programs see the all-on SINR (their backlog prices already carry what collisions cost); in the
        # FDM world every radio with traffic is on the air, so every program sees the all-on SINR
        random_access = spec.channel.mac == "random_access"
        mode = "mean" if directive.objective == "min_power" and random_access else "all_on"
        codec = ObservationCodec(spec, solver.layout, (lo, hi), scheme=self.scheme,
                                 interference=mode)  # raises on a small message
        self.program, self.node_program, self.role, self.solver, self.codec = program, node, node.role, solver, codec
        self.gap = fit_gap(spec.channel).gap_linear
        self.directive = directive

    def set_directive(self, directive: Directive) -> None:
        """Live re-programming: recompile, re-instantiate; the current power and rates are the start point.

        The new solver starts from what the node observes (its current power and rates); prices of
        the old program are carried over when both programs keep them (``lam``, ``path_price``).
        """
        old = getattr(self, "solver", None)
        self._program_for(directive)
        self._planner = self._make_planner(self.spec)
        for name in ("lam", "path_price"):
            if old is not None and isinstance(getattr(old, name, None), dict) and hasattr(self.solver, name):
                setattr(self.solver, name, dict(getattr(old, name)))
        self._status = {"ok": True, "status": f"reprogrammed: {directive.objective} {directive.layers}"}

    def status(self) -> dict[str, Any]:
        return dict(self._status)

    # -- control ---------------------------------------------------------------------------------
    def act(self, observation: Observation) -> Action:
        if self._routes is None:  # start-up routes: what a scheme that does not route keeps
            self._routes = np.asarray(observation["L3_network"]["next_hop"], dtype=np.int64).copy()
        inbox = self.codec.inbox(observation)
        action = None
        try:
            inputs = self.codec.build(observation, inbox, self._step)
            if self._planner is not None:
                self._observe_plan(observation, inputs)
            solution, message = self.solver.step(inputs)
            failure = solution.status if solution.failed else None
            if not (solution.failed and self._last is not None):
                action = self._to_action(observation, solution, message, inputs, inbox)
        except Exception as exc:  # a broken node program must not bring the node down
            solution, action = None, None
            failure = f"failed: {type(exc).__name__}: {exc}"
        self._step += 1
        if action is None:
            self._failures += 1
            self._status = {"ok": False, "status": failure, "failures": self._failures, "step": self._step}
            return self._keep_last(observation)
        if solution.failed:
            self._failures += 1
            self._status = {"ok": False, "status": failure, "failures": self._failures, "step": self._step}
        else:
            self._status = {"ok": True, "status": solution.status, "failures": self._failures, "step": self._step,
                            "clipped_message_values": self.codec.clipped}
        self._last = {k: (np.copy(v) if isinstance(v, np.ndarray) else v) for k, v in action.items()}
        return action

    def _plan_fits(self, spec: PolicySpec) -> str | None:
        """None where the plan applies to this directive and world, else why not (for the error)."""
        d = self.directive
        if spec.channel.mac != "fdm" or spec.num_nodes > PLAN_MAX_NODES:
            return f"on channel.mac {spec.channel.mac!r} with {spec.num_nodes} nodes"
        if d.objective != "max_log_rate":
            return f"with objective {d.objective!r}"
        missing = [layer for layer in PLAN_LAYERS if not d.optimizes(layer)]
        if missing:
            return f"with layers {tuple(d.layers)} (missing {', '.join(missing)})"
        if d.constraints or d.hold or d.fixed_next_hop:
            return "with constraints, held nodes or fixed next hops in the directive"
        return None

    def _observe_plan(self, observation: Observation, inputs: NodeInputs) -> None:
        msgs = observation["messages"]
        valid = np.asarray(msgs["valid"], dtype=bool)
        raw = [np.asarray(v, dtype=float) for v, ok in zip(msgs["values"], valid, strict=True) if ok]
        active = tuple(bool(a) for a in np.asarray(observation["L4_transport"]["session_active"], dtype=bool))
        self._planner.observe(self._step, inputs.neighbor_gain, inputs.position_m, raw, inputs.noise_w, active)

    def _apply_plan(self, action: Action) -> bool:
        """Replace the next hops, power, rates and band by the plan in force; False when there is none."""
        plan = self._planner.plan if self._planner is not None else None
        if plan is None:
            return False
        me, space = self.spec.index, self.spec.action_space
        planned_hops = plan.next_hop(me)
        for s in plan.active:
            # off the planned path, or a session the plan cannot route: no next hop, so bits left queued
            # here from an earlier route do not take airtime (and interference) the plan does not count
            action["next_hop"][s] = planned_hops.get(s, self.spec.num_nodes)
        if plan.transmits(me):
            action["tx_power_dbm"] = np.clip(np.array([plan.tx_power_dbm[me]], dtype=np.float32),
                                             space["tx_power_dbm"].low, space["tx_power_dbm"].high)
        own = set(self.spec.sources_of())
        for s in plan.sessions:
            if s in own:
                action["set_rate"][s] = 1
                action["source_rate_bps"][s] = np.float32(plan.rate(s))
        if plan.positions_m is not None and self.role.optimizes_location and not self.spec.hold:
            action["motion_mode"] = MOTION_POSITION
            action["position_m"] = np.clip(np.asarray(plan.positions_m[me], dtype=np.float32),
                                           space["position_m"].low, space["position_m"].high)
        return True

    def _keep_last(self, observation: Observation) -> Action:
        """The last good action, with a hover instead of a stale motion setpoint."""
        action = hover_action(self.spec, observation)
        if self._last is None:  # nothing decided yet: keep what the radio is doing
            action["next_hop"] = self._routes.copy()
            return action
        for key in ("tx_power_dbm", "next_hop", "set_rate", "source_rate_bps", "message", "sub_band"):
            if key in self._last:
                action[key] = np.copy(self._last[key])
        return action

    def _next_hops(self, observation: Observation, solution: NodeSolution) -> np.ndarray:
        """The observed next hops, replaced where the program chooses the route."""
        hops = np.asarray(observation["L3_network"]["next_hop"], dtype=np.int64).copy()
        n = self.spec.num_nodes
        for s, nh in solution.next_hop.items():
            if s in self.role.next_hop_candidates and 0 <= int(nh) <= n:
                hops[s] = int(nh)
        return hops

    def _to_action(self, observation: Observation, solution: NodeSolution, message: np.ndarray,
                   inputs: NodeInputs, inbox: dict[int, np.ndarray]) -> Action:
        spec = self.spec
        space = spec.action_space
        action = hover_action(spec, observation)
        power = np.float32(np.clip(w_to_dbm(solution.power_w), self.codec.p_min_dbm, self.codec.p_max_dbm))
        action["tx_power_dbm"] = np.clip(np.array([power], dtype=np.float32), space["tx_power_dbm"].low,
                                         space["tx_power_dbm"].high)
        set_rate = np.zeros(spec.num_sessions, dtype=np.int8)
        rates = np.asarray(action["source_rate_bps"], dtype=np.float32).copy()
        for s, r in solution.rates_bps.items():
            if np.isfinite(r):
                set_rate[s] = 1
                rates[s] = r
        action["set_rate"] = set_rate
        action["source_rate_bps"] = np.clip(rates, space["source_rate_bps"].low, space["source_rate_bps"].high)
        hops, distance, hop_count = self._route(observation, self._next_hops(observation, solution), inputs, inbox,
                                                message)
        action["next_hop"] = hops
        planned = self._apply_plan(action)
        # with planning on, the free relays wait where they are for the first planning round (flying first
        # moves them out of the geometry the plan measures); after it they fly as without, except to a
        # flying plan's target, or while every link of the holding plan in force is clean
        waiting = self._planner is not None and (
            not self._planner.planned_epochs
            or (planned and (self._planner.plan.positions_m is not None or self._planner.links_clean)))
        if self.role.optimizes_location and not spec.hold and not waiting:
            target = solution.position_setpoint_m
            if target is None or not np.all(np.isfinite(target)):
                target = self._motion(observation, inputs, inbox, message)
            if target is not None and np.all(np.isfinite(target)):
                action["motion_mode"] = MOTION_POSITION
                action["position_m"] = np.clip(np.asarray(target, dtype=np.float32),
                                               space["position_m"].low, space["position_m"].high)
        n = spec.num_nodes
        forwarded = {s: int(nh) for s, nh in enumerate(action["next_hop"])
                     if s in inputs.next_hop and 0 <= nh < n and nh != spec.index}
        if "sub_band" in space.spaces:
            action["sub_band"] = self._sub_band(observation, inputs, inbox, sorted(set(forwarded.values())))
            if planned and self._planner.plan.transmits(spec.index):
                action["sub_band"] = int(self._planner.plan.sub_band[spec.index])
        carried = self.codec.carried_rates(observation, self.codec.upstream(observation, inbox),
                                           {s: float(action["source_rate_bps"][s]) if set_rate[s] else r
                                            for s, r in inputs.source_rate_bps.items()})
        action["message"] = self.codec.encode(message, forwarded, carried, distance, hop_count)
        if self._planner is not None:
            action["message"][self._planner.offset:self._planner.message_end] = self._planner.block()
        return action

    def _sub_band(self, observation: Observation, inputs: NodeInputs, inbox: dict[int, np.ndarray],
                  receivers: list[int]) -> int:
        """The MAC-layer step (`controllers.sub_bands`) where the directive opts in the MAC layer, else
        the channel plan's rule (value K)."""
        k_count = self.spec.channel.num_channels
        if not self._chooses_bands(inputs) or not receivers:
            return self._band if self._band is not None else k_count
        context = self._band_context(observation, inputs, inbox)
        value, decodes, allowed = band_values(receivers=receivers, **context)
        # under "turns" one change per turn: a node that re-routed keeps its band this time
        in_phase = (self._my_turn() and self._rerouted_at != self._step if self._schedule == "turns"
                    else (self._step + self.spec.index) % BAND_HOLD_STEPS == 0)
        own_weight = self._own_weights(inbox)
        choice = choose_band(context["current_band"], value, decodes, allowed,
                             sum(own_weight.get(k, 0.0) for k in receivers), in_phase)
        if choice.switched or self._band is not None:
            self._band = choice.band
        return self._band if self._band is not None else k_count

    def _chooses_bands(self, inputs: NodeInputs) -> bool:
        return (self.directive.optimizes("mac") and self.spec.channel.num_channels > 1
                and inputs.tx_power_w > 0.0)

    def _own_weights(self, inbox: dict[int, np.ndarray]) -> dict[int, float]:
        """receiver -> the power weight ψ it publishes for this node's link into it."""
        weights: dict[int, float] = {}
        for j, msg in inbox.items():
            for tx, *_rest in self.codec.layout.slots(msg):
                if tx >= 0 and round(tx) == self.spec.index:
                    weights[j] = max(float(_rest[2]), 0.0)
        return weights

    def _band_context(self, observation: Observation, inputs: NodeInputs,
                      inbox: dict[int, np.ndarray]) -> dict[str, Any]:
        """Everything `band_values` needs but the receivers: the node's band, power and gains, what its
        neighbors publish (received power per band, their in-links' prices and rooms)."""
        lay, me = self.codec.layout, self.spec.index
        k_count = self.spec.channel.num_channels
        current = int(np.clip(round(float(np.asarray(observation["L1_physical"]["sub_band"]).ravel()[0])), 0,
                              k_count - 1))
        busy: dict[int, set[int]] = {}
        others: list[tuple[int, int, float, float, float]] = []
        for j, msg in inbox.items():
            for tx, ch, _lam, psi, m, room, _w in lay.slots(msg):
                if tx < 0 or round(tx) == me:
                    continue
                busy.setdefault(j, set()).add(int(np.rint(ch)))
                others.append((j, int(np.rint(ch)), float(m), float(room), float(psi)))
        return {
            "power_w": inputs.tx_power_w, "current_band": current, "gain_to": inputs.neighbor_gain,
            "received_w": {j: np.asarray(msg[lay.received], dtype=float) for j, msg in inbox.items()},
            "own_weight": self._own_weights(inbox), "other_links": others, "busy": busy, "zeta": self.codec.zeta,
            "noise_w": inputs.noise_w, "decode_sinr": self._decode_sinr,
            "measured_sinr": {link.rx: float(link.sinr) for link in inputs.out_links},
        }

    def _motion(self, observation: Observation, inputs: NodeInputs, inbox: dict[int, np.ndarray],
                message: np.ndarray) -> np.ndarray | None:
        """Projected Lagrangian ascent on the node's position (module docstring), or None with no gradient."""
        spec, me, lay = self.spec, self.spec.index, self.codec.layout
        eta = float(spec.channel.path_loss_exponent)
        here = np.asarray(inputs.position_m, dtype=float)
        net = observation["L3_network"]
        ids = np.asarray(net["neighbor_id"], dtype=int)
        in_range = np.asarray(net["neighbor_in_range"], dtype=bool)
        seen = np.asarray(net["neighbor_position_m"], dtype=float)
        where = {int(j): seen[k] for k, j in enumerate(ids) if in_range[k] and 0 <= j < spec.num_nodes}
        where.update({j: np.asarray(msg[lay.position], dtype=float) for j, msg in inbox.items()})

        def grad_ln_gain(j: int) -> np.ndarray:  # ∇_{π_me} ln G(me, j) = η(π_j − π_me)/d² beyond d_0 = 1 m
            delta = where[j] - here
            d2 = float(delta @ delta)
            return eta * delta / d2 if d2 > 1.0 else np.zeros(3)

        grad = np.zeros(3)
        weight = 0.0
        for j, msg in inbox.items():  # the links it transmits on, and the other links its neighbors receive
            if j not in where:
                continue
            for tx, ch, _lam, psi, m, *_ in lay.slots(msg):
                if tx < 0:
                    continue
                if round(tx) == me:
                    grad += psi * grad_ln_gain(j)
                    weight += abs(psi)
                elif inputs.tx_power_w > 0.0 and inputs.out_links:
                    zeta = self.codec.zeta[inputs.channel, int(np.clip(round(ch), 0, self.codec.num_channels - 1))]
                    grad -= m * zeta * inputs.neighbor_gain.get(j, 0.0) * inputs.tx_power_w * grad_ln_gain(j)
        own = {round(row[0]): float(row[3]) for row in lay.slots(message) if row[0] >= 0}
        for link in inputs.in_links:  # the links it receives: toward the transmitter, away from interferers
            psi = own.get(link.tx, 0.0)
            if psi <= 0.0 or link.tx not in where:
                continue
            term = grad_ln_gain(link.tx)
            for j, msg in inbox.items():
                p_j = float(msg[lay.power])
                if j == link.tx or j not in where or not p_j > 0.0:
                    continue
                zeta = self.codec.zeta[int(np.clip(round(float(msg[lay.channel])), 0, self.codec.num_channels - 1)),
                                       link.channel]
                term = term - zeta * inputs.neighbor_gain.get(j, 0.0) * p_j / link.interference_w * grad_ln_gain(j)
            grad += psi * term
            weight += psi
        if weight <= 0.0 or not np.all(np.isfinite(grad)):
            return None
        scaled = grad / weight  # 1/m: a single unbalanced link at d metres gives η/d
        reach = spec.flight.max_speed_mps * spec.control_period_s
        length = float(np.linalg.norm(scaled)) * MOTION_GAIN_M2
        if length <= 0.0:
            return None
        target = here + scaled / np.linalg.norm(scaled) * min(reach, length)
        lo = np.asarray(spec.bounds_min_m, dtype=float) + MOTION_MARGIN_M
        hi = np.asarray(spec.bounds_max_m, dtype=float) - MOTION_MARGIN_M
        lo[2], hi[2] = max(lo[2], MOTION_ALTITUDE_M[0]), min(hi[2], MOTION_ALTITUDE_M[1])
        hi = np.maximum(hi, lo)
        target = np.clip(target, lo, hi)
        d_safe = float(spec.flight.min_separation_m)
        for j in sorted(where):  # sequential pairwise push-apart
            delta = target - where[j]
            d = float(np.linalg.norm(delta))
            if d < d_safe:
                away = delta / d if d > 1e-9 else np.array([0.0, 0.0, 1.0])
                target = np.clip(where[j] + d_safe * away, lo, hi)
        step = target - here
        if float(np.linalg.norm(step)) > reach:  # the push-apart must not exceed the speed limit either
            target = np.clip(here + step * (reach / float(np.linalg.norm(step))), lo, hi)
        return self._keep_links(here, target, inputs, where, eta)

    def _keep_links(self, here: np.ndarray, target: np.ndarray, inputs: NodeInputs,
                    where: dict[int, np.ndarray], eta: float) -> np.ndarray:
        """Shorten the step (halving, up to 6 times, else stay) until the weakest link the node serves keeps
        a predicted full-power SNR, G·(d/d')^η·p_max/N, of at least min(γ_move, what it has now), γ_move
        the SNR at which the link alone loses ``MOTION_LINK_PER`` of its packets (12.5 dB for 1024-byte GMSK):
        motion trades interference for signal along the links the node serves, never the links."""
        partners = {link.tx for link in inputs.in_links} | {link.rx for link in inputs.out_links}
        floor = float(sinr_for_packet_error_rate(MOTION_LINK_PER, self.spec.channel))

        known = [j for j in partners if j in where and inputs.neighbor_gain.get(j, 0.0) > 0.0]

        def weakest_snr(point: np.ndarray) -> float:
            snr = [inputs.neighbor_gain[j] * (max(float(np.linalg.norm(where[j] - here)), 1.0)
                                               / max(float(np.linalg.norm(where[j] - point)), 1.0)) ** eta
                   * inputs.p_max_w / inputs.noise_w for j in known]
            return min(snr) if snr else math.inf

        required = min(floor, weakest_snr(here))

        def keeps(point: np.ndarray) -> bool:
            return weakest_snr(point) >= required * (1.0 - 1e-9)

        step = target - here
        for _ in range(6):
            if keeps(here + step):
                return here + step
            step = step / 2.0
        return here.copy()

    def _route(self, observation: Observation, hops: np.ndarray, inputs: NodeInputs,
               inbox: dict[int, np.ndarray], message: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Price-based Bellman–Ford (module docstring): the next hops after switching, D_i^s and hop counts."""
        spec, me, codec = self.spec, self.spec.index, self.codec
        s_count, n = spec.num_sessions, spec.num_nodes
        distance = np.full(s_count, -1.0)
        net, phys = observation["L3_network"], observation["L1_physical"]
        active = np.asarray(observation["L4_transport"]["session_active"], dtype=bool)
        ids = np.asarray(net["neighbor_id"], dtype=int)
        in_range = np.asarray(net["neighbor_in_range"], dtype=bool)
        slot_of = {int(j): k for k, j in enumerate(ids) if 0 <= j < n and in_range[k]}
        sinr_out = 10.0 ** (np.asarray(phys["sinr_out_db"], dtype=float) / 10.0)
        cap = np.maximum(np.asarray(shannon_capacity_bps(sinr_out, self.gap, spec.channel), dtype=float), 1e-3)
        airtime_s = spec.channel.packet_bits / cap  # τ: one packet's transmission time on each link
        own_delay = self._own_link_prices(inputs, inbox, message)
        routes = self.directive.optimizes("network")
        hop_count = np.full(s_count, -1.0)
        heard = {k: codec.hop_count_of(inbox[k]) for k in slot_of if k in inbox and k != me}
        for s in range(s_count):
            if not active[s]:
                continue
            if bool(net["is_destination"][s]):
                distance[s] = 0.0
                hop_count[s] = 0.0
                continue
            counts = [float(h[s]) for h in heard.values() if h[s] >= 0.0]
            if counts:
                hop_count[s] = 1.0 + min(counts)
            # the node's routing-table entry, on the session's path or not (a broken path puts
            # nobody on it, and the table must still repair itself)
            current = int(hops[s]) if 0 <= int(hops[s]) < n and int(hops[s]) != me else None
            values: dict[int, float] = {}
            for k, slot in slot_of.items():
                msg = inbox.get(k)
                if msg is None or k == me:
                    continue
                downstream = float(codec.distance_of(msg)[s])
                if downstream < 0.0:
                    continue
                # loop freedom: besides the current next hop, only neighbors one hop closer to the
                # destination (hop counts over the heard neighbors, flooded in the messages), or, with
                # the "distance" rule, neighbors whose advertised distance is below this node's own
                # last one (DUAL's feasibility condition: such a neighbor cannot route through it)
                if k != current and not self._feasible(s, k, heard, hop_count, downstream):
                    continue
                values[k] = float(airtime_s[slot]) + downstream
            if not values:
                continue
            best = min(values, key=values.get)
            chosen = current if current in values else best
            may_route = routes and self.agent not in self.directive.fixed_next_hop
            if may_route and (current is None or (
                    best != current
                    and (current not in values or values[best] < ROUTE_SWITCH_RATIO * values[current])
                    and self._may_switch_route(s))):
                hops[s] = best
                chosen = best
                self._last_switch[s] = self._step
                self._rerouted_at = self._step
            distance[s] = own_delay.get(s, 0.0) + values[chosen]
        self._advertised = distance.copy()
        return hops, distance, hop_count

    def _feasible(self, session: int, k: int, heard: dict[int, np.ndarray], hop_count: np.ndarray,
                  downstream: float) -> bool:
        """May neighbor k become this node's next hop for ``session`` without forming a loop?"""
        closer = bool(0.0 <= heard[k][session] < hop_count[session])
        if self.loop_rule == "hops":
            return closer
        mine = float(self._advertised[session]) if self._advertised is not None else -1.0
        return closer or (mine > 0.0 and float(downstream) < mine)

    def _my_turn(self) -> bool:
        """This node's turn to change a discrete choice under the "turns" schedule."""
        return self._step % TURN_STEPS == 0 and (self._step // TURN_STEPS) % self.spec.num_nodes == self.spec.index

    def _may_switch_route(self, session: int) -> bool:
        if self._schedule == "turns":
            return self._my_turn()
        return (self._step - self._last_switch[session] >= ROUTE_HOLD_STEPS
                and (self._step + self.spec.index) % ROUTE_HOLD_STEPS == 0)

    def _own_link_prices(self, inputs: NodeInputs, inbox: dict[int, np.ndarray],
                         message: np.ndarray) -> dict[int, float]:
        """session -> the congestion price (s) of the link it leaves this node on: the queueing delay it
        published (backlog prices) or λ·L of the link as the next hop reports it (model prices, L the
        packet size); 0 when unknown."""
        lay = self.codec.layout
        published = np.asarray(message[lay.out_price], dtype=float)
        prices: dict[int, float] = {}
        for s, nh in inputs.next_hop.items():
            if getattr(self.solver, "prices", "model") == "backlog":
                prices[s] = max(float(published[s]), 0.0)
                continue
            msg = inbox.get(nh)
            if msg is None:
                continue
            for tx, _c, lam, *_ in lay.slots(msg):
                if round(tx) == self.spec.index and lam > 0.0:
                    prices[s] = float(lam) * self.spec.channel.packet_bits  # s/bit → s per packet
        return prices


__all__ = ["BACKLOG_PRICE_OPTIONS", "DEFAULT_DIRECTIVE", "SwarmControlPolicy", "default_directive"]
