"""End-to-end benchmark of the Control Framework: readiness, node solve time, iteration time, optimality gap.

    python -m decomposition.benchmark [--sizes 8 100 1000] [--iterations 100 500 2000] [--seed 0]
                                      [--max-seconds 3600]

One directive (max_log_rate over the physical and transport layers: fixed positions, min-hop
routes) on s3 (8 nodes) and on the generated grid swarms ``swarm(n)`` for the other sizes. Per size:

1. directive → every node program ready (validate, NCP, decomposition, index sets,
   ``instantiate_all``), timed by `decomposition.bench_compile.run_once` (*cold*: symbolic caches
   cleared; *warm*: best of 3 with them filled), beside the paper's < 3 s and our targets;
2. the per-node sub-problem solve time: every ``solver.step`` of a short run of the per-node harness
   (`run_distributed`, ``PROBE_ITERATIONS``) timed, median over nodes and iterations;
3. one distributed iteration for all nodes (wall, median): in the per-node harness (the nodes one
   after another on one core: the sum of the node solves plus the harness) and in the batch engine
   (`decomposition.batch.run_batch`: the same node programs as array operations, equal to the
   per-node run to 1e-9), which runs the long trajectories;
4. the optimality gap δ = exp((U − U_run)/S) − 1 (`runtime.gap_metric`) of the *delivered* objective
   (rates scaled to what the links carry) after each checkpoint, against the certified bracket
   U_lb ≤ U* ≤ U_ub of `decomposition.reference.convex_bound` (the exact convex form of this
   problem): δ against U_ub is an upper bound on the true gap (printed "≤"), against U_lb a lower
   bound; "stays ≤ 1 % from" is the first iteration after which the upper bound never exceeds 1 %.

Wall time per size is capped by ``--max-seconds``: the reference gets ``REFERENCE_SHARE`` of it (in a
child process, killed past its share; then δ is "n/a"); the batch run gets what is left, and stops at
the largest checkpoint that fits (the later checkpoints print "n/a (budget)").
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from unittest import mock

import numpy as np
from tqdm import tqdm

from decomposition import bench_compile
from decomposition.batch import run_batch
from decomposition.compile import compile_directive
from decomposition.directive import Directive
from decomposition.reference.convex_bound import bracket_log_rate
from decomposition.roles import NodeRole
from decomposition.runtime import DistributedTrace, gap_metric, power_limits_w, run_distributed
from decomposition.solvers import make_node_solver
from decomposition.solvers.base import NodeInputs, NodeSolution, NodeSolver
from decomposition.state import LinkSet, NetworkState
from swarm_env import scenarios
from swarm_env.arguments import integer, number
from swarm_env.benchmarking import MISSED, misses_target
from swarm_env.scenario import Scenario

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))
PAPER_READY_S = 3.0  # Bertizzolo et al.: directive to deployed programs in < 3 s
READY_TARGET_S = {8: 0.1, 1000: 2.0}  # ours: < 100 ms at 8 nodes, < 2 s at 1000
GAP_GOAL = 0.01  # δ ≤ 1 % ...
GAP_GOAL_ITERATIONS = {8: 100, 100: 500, 1000: 2000}  # ... within this many iterations
REFERENCE_SHARE = 0.6  # of --max-seconds
BUDGET_MARGIN = 0.9  # of the time left, for the batch run (its length is estimated from a probe)
PROBE_ITERATIONS = 3
# the control channel's sensitivity: broadcasts heard down to this SNR at full power (a spread-spectrum
# control channel; at the harness default of 0 dB the 1000-node swarm stalls at δ ≈ 12.5 %, because a
# transmitter cannot price the interference it causes at receivers it does not hear, MATH.md §6)
CONTROL_RANGE_DB = -10.0


SWARM_MIN_RATE_BPS = 10.0  # generated swarms: a floor that keeps Σ log r finite, not a QoS constraint


def scenario_for(n: int) -> Scenario:
    """s3 for 8 nodes (the paper's office scenario), the generated grid swarm otherwise.

    The swarm's sessions get a 10 bit/s rate floor instead of the generator's 1 kbit/s: at 1 000 nodes
    up to 38 sessions share a link and 1 kbit/s each is not feasible (the floors would be the binding
    constraint, not the optimization); at 100 nodes no optimal rate is near either floor.
    """
    if n == 8:
        return scenarios.get("s3")
    swarm = scenarios.swarm(n)
    return replace(swarm, sessions=tuple(replace(s, min_rate_bps=SWARM_MIN_RATE_BPS) for s in swarm.sessions))


class TimedSolver:
    """Wraps a node program: times every ``step`` into ``sink``; ``on_step`` runs after it (progress)."""

    def __init__(self, inner: NodeSolver, sink: list[float], on_step: Callable[[], None] | None = None) -> None:
        self.inner = inner
        self.layout = inner.layout
        self.sink = sink
        self.on_step = on_step

    def step(self, inputs: NodeInputs) -> tuple[NodeSolution, np.ndarray]:
        t0 = time.perf_counter()
        out = self.inner.step(inputs)
        self.sink.append(time.perf_counter() - t0)
        if self.on_step is not None:
            self.on_step()
        return out


@dataclass
class Reference:
    """What the benchmark keeps of the certified bracket (or why it has none)."""

    lower: float | None
    upper: float | None
    status: str
    wall_s: float

    @property
    def note(self) -> str:
        if self.upper is None:
            return self.status
        return (f"U_lb = {self.lower:.5f} <= U* <= U_ub = {self.upper:.5f} in {self.wall_s:.1f} s "
                f"(convex_bound: exact convex form, dual bound; {self.status})")


def _reference_child(scenario: Scenario, state: NetworkState, conn) -> None:
    try:
        links = LinkSet.from_state(state, scenario)
        p_lo, p_hi = power_limits_w(DIRECTIVE, scenario)
        r_lo = np.array([se.min_rate_bps for se in scenario.sessions])
        r_hi = np.array([se.max_rate_bps for se in scenario.sessions])
        got = bracket_log_rate(links, scenario, p_lo, p_hi, r_lo, r_hi)
        conn.send(("ok", got.lower, got.upper, f"{got.rounds} AL rounds"))
    except Exception as exc:  # reported as the reason for "n/a"
        conn.send(("error", None, None, f"{type(exc).__name__}: {str(exc)[:200]}"))
    finally:
        conn.close()


def reference(scenario: Scenario, state: NetworkState, timeout_s: float) -> Reference:
    """`bracket_log_rate` in a child process, killed after ``timeout_s`` (tqdm shows the seconds)."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    t0 = time.perf_counter()
    proc = ctx.Process(target=_reference_child, args=(scenario, state, child), daemon=True)
    proc.start()
    child.close()
    got = None
    with tqdm(total=round(timeout_s), unit="s", desc=f"reference {scenario.name}", leave=False,
              file=sys.stderr) as bar:
        while time.perf_counter() - t0 < timeout_s:
            if parent.poll(1.0):
                got = parent.recv()
                break
            if not proc.is_alive() and not parent.poll(0):
                break
            bar.n = min(bar.total, round(time.perf_counter() - t0))
            bar.refresh()
    wall = time.perf_counter() - t0
    if proc.is_alive():
        proc.terminate()
    proc.join(5.0)
    parent.close()
    if got is None:
        return Reference(None, None, f"n/a: the reference did not finish within {timeout_s:.0f} s (killed)", wall)
    kind, lower, upper, status = got
    if kind != "ok":
        return Reference(None, None, f"n/a: the reference raised {status}", wall)
    return Reference(float(lower), float(upper), status, wall)


@dataclass
class SizeResult:
    """Every figure of one swarm size."""

    name: str
    nodes: int
    links: int
    sessions: int
    ready_cold_s: float
    ready_warm_s: float
    ref: Reference
    iterations_run: int = 0
    node_solve_s: list[float] = field(default_factory=list)
    per_node_iteration_s: float = math.nan  # per-node harness, median of the probe
    trace: DistributedTrace | None = None  # the batch run
    skipped: str = ""  # why the batch run did not reach every checkpoint

    def deltas(self, bound: str = "upper") -> np.ndarray:
        """δ per iteration against U_ub (an upper bound on the true gap) or U_lb (a lower bound)."""
        value = self.ref.upper if bound == "upper" else self.ref.lower
        if value is None or self.trace is None or self.iterations_run == 0:
            return np.array([])
        u = self.trace.delivered_objective[: self.iterations_run]
        return np.array([gap_metric(float(x), value, self.sessions) for x in u])


def ready_times(scenario: Scenario, state: NetworkState) -> tuple[float, float]:
    """Directive → all node programs ready, cold and warm (best of 3), via `bench_compile.run_once`."""
    with mock.patch.object(bench_compile, "DIRECTIVE", DIRECTIVE):
        cold, _ = bench_compile.run_once(scenario, state, cold=True)
        warm = min(bench_compile.run_once(scenario, state, cold=False)[0] for _ in range(3))
    return cold, warm


def per_node_probe(scenario: Scenario, state: NetworkState, roles: Sequence[NodeRole], seed: int,
                   sink: list[float], control_range_db: float = CONTROL_RANGE_DB) -> DistributedTrace:
    """``PROBE_ITERATIONS`` of the per-node harness with every node's step timed into ``sink``."""
    with tqdm(total=PROBE_ITERATIONS, unit="it", desc=f"per-node {scenario.name}", leave=False,
              file=sys.stderr) as bar:
        solvers = [TimedSolver(make_node_solver(DIRECTIVE, role, scenario), sink,
                               (lambda: bar.update(1)) if i == 0 else None) for i, role in enumerate(roles)]
        return run_distributed(DIRECTIVE, scenario, state, roles, iterations=PROBE_ITERATIONS, seed=seed,
                               solvers=solvers, control_range_db=control_range_db)


def iterations_that_fit(left_s: float, per_iteration_s: float, want: int) -> int:
    """Batch iterations to run: ``want``, or as many as `BUDGET_MARGIN` of the time left allows (<= 0:
    none fits)."""
    if per_iteration_s <= 0:
        return want
    return min(want, int(BUDGET_MARGIN * left_s / per_iteration_s))


def bench_size(n: int, checkpoints: Sequence[int], seed: int, max_seconds: float,
               control_range_db: float = CONTROL_RANGE_DB) -> SizeResult:
    """All figures for one size within ``max_seconds`` of wall time."""
    t_start = time.perf_counter()
    scenario = scenario_for(n)
    state = NetworkState.from_scenario(scenario, seed=seed)
    links = LinkSet.from_state(state, scenario)
    cold, warm = ready_times(scenario, state)
    programs = compile_directive(DIRECTIVE, scenario, state=state, seed=seed).instantiate_all()
    roles = [programs[nid].role for nid in scenario.node_ids]
    ref = reference(scenario, state, REFERENCE_SHARE * max_seconds)
    result = SizeResult(scenario.name, scenario.num_nodes, links.num_links, int(state.session_active.sum()),
                        cold, warm, ref)
    sink: list[float] = []
    probe = per_node_probe(scenario, state, roles, seed, sink, control_range_db)
    result.node_solve_s, result.per_node_iteration_s = sink, float(np.median(probe.iteration_time_s))
    want = max(checkpoints)
    quick = run_batch(DIRECTIVE, scenario, state, roles, iterations=PROBE_ITERATIONS, seed=seed,
                      control_range_db=control_range_db)
    per_iteration = float(np.median(quick.iteration_time_s))
    left = max_seconds - (time.perf_counter() - t_start)
    run = iterations_that_fit(left, per_iteration, want)
    if run < want:
        result.skipped = (f"budget: {left:.0f} s left after compile, reference and probes, "
                          f"{per_iteration:.3f} s per batch iteration -> {max(run, 0)} of {want} iterations")
    if run < 1:
        return result
    with tqdm(total=1, desc=f"batch {scenario.name} ({run} it)", leave=False, file=sys.stderr) as bar:
        result.trace = run_batch(DIRECTIVE, scenario, state, roles, iterations=run, seed=seed,
                                 control_range_db=control_range_db)
        bar.update(1)
    result.iterations_run = run
    return result


def _fmt_gap(delta: float, sign: str) -> str:
    return f"{sign} {100.0 * delta:.2f} %"


def stays_within_goal(result: SizeResult) -> str:
    """The first iteration after which the upper bound on δ stays ≤ 1 % (or why none is known)."""
    deltas = result.deltas("upper")
    if deltas.size == 0:
        return "n/a"
    bad = np.flatnonzero(deltas > GAP_GOAL)
    if bad.size == 0:
        return "1"
    if bad[-1] + 1 >= deltas.size:
        return f"none in {result.iterations_run}"
    return str(int(bad[-1]) + 2)


def report(results: Sequence[SizeResult], checkpoints: Sequence[int], seed: int,
           control_range_db: float = CONTROL_RANGE_DB) -> str:
    """The benchmark's tables as text."""
    lines = [f"Directive: {DIRECTIVE.objective}, layers {'+'.join(DIRECTIVE.layers)} (fixed positions, "
             f"min-hop routes), seed {seed}, control broadcasts heard down to {control_range_db:g} dB SNR", "",
             "(1) directive -> all node programs ready   (2) per-node sub-problem solve   "
             "(3) one distributed iteration, all nodes: per-node harness (sequential) / batch engine"]
    head = (f"{'scenario':>10} {'nodes':>6} {'links':>6} {'sess':>5} | {'ready cold':>10} {'ready warm':>10} "
            f"{'paper':>6} {'target':>7} {'met c/w':>13} | {'node solve med':>14} | {'iteration med':>13} "
            f"{'node solves/it':>14} {'batch it med':>12} {'iters':>6}")
    lines += [head, "-" * len(head)]
    for r in results:
        target = READY_TARGET_S.get(r.nodes)
        met = "—" if target is None else "/".join(
            MISSED if misses_target(t, target) else "yes" for t in (r.ready_cold_s, r.ready_warm_s))
        solve = f"{1e3 * float(np.median(r.node_solve_s)):.3f} ms" if r.node_solve_s else "n/a"
        per_node = f"{1e3 * r.per_node_iteration_s:.1f} ms" if math.isfinite(r.per_node_iteration_s) else "n/a"
        solves = f"{1e3 * float(np.sum(r.node_solve_s)) / PROBE_ITERATIONS:.1f} ms" if r.node_solve_s else "n/a"
        if r.trace is not None and r.trace.iterations:
            batch = f"{1e3 * float(np.median(r.trace.iteration_time_s)):.2f} ms"
        else:
            batch = "n/a"
        lines.append(f"{r.name:>10} {r.nodes:>6} {r.links:>6} {r.sessions:>5} | {r.ready_cold_s:>8.3f} s "
                     f"{r.ready_warm_s:>8.3f} s {'< 3 s':>6} {'—' if target is None else f'< {target:g} s':>7} "
                     f"{met:>13} | {solve:>14} | {per_node:>13} {solves:>14} {batch:>12} {r.iterations_run:>6}")
    lines += ["", "(4) optimality gap δ = exp((U − U_run)/S) − 1 of the delivered objective against the certified "
              f"bracket U_lb <= U* <= U_ub (goal δ <= {100 * GAP_GOAL:g} % at 8 nodes in <= 100 iterations, "
              "100 in <= 500, 1000 in <= 2000)"]
    head = (f"{'scenario':>10} {'iters':>6} | {'U delivered':>11} {'U nominal':>10} {'violation':>10} | "
            f"{'U_ub':>10} {'δ (upper)':>11} {'δ (lower)':>11} | {'goal':>14} {'met':>6}")
    lines += [head, "-" * len(head)]
    for r in results:
        goal_it = GAP_GOAL_ITERATIONS.get(r.nodes)
        rows = list(checkpoints)
        if 0 < r.iterations_run < rows[-1] and r.iterations_run not in rows:  # the last iteration the budget allowed
            rows = sorted([*rows, r.iterations_run])
        upper, lower = r.deltas("upper"), r.deltas("lower")
        ref_s = "n/a" if r.ref.upper is None else f"{r.ref.upper:.4f}"
        for c in rows:
            goal = "—" if goal_it is None or c != goal_it else f"≤ 1 % by {goal_it}"
            if r.trace is None or c > r.iterations_run:
                lines.append(f"{r.name:>10} {c:>6} | {'n/a (budget)':>11} {'':>10} {'':>10} | {ref_s:>10} "
                             f"{'n/a':>11} {'n/a':>11} | {goal:>14} {'n/a' if goal != '—' else '—':>6}")
                continue
            u, nominal, viol = (float(a[c - 1]) for a in (r.trace.delivered_objective, r.trace.objective,
                                                            r.trace.violation))
            if upper.size == 0:
                up_s, lo_s, met = "n/a", "n/a", "n/a" if goal != "—" else "—"
            else:
                up_s, lo_s = _fmt_gap(upper[c - 1], "≤"), _fmt_gap(lower[c - 1], "≥")
                met = "—" if goal == "—" else (MISSED if upper[c - 1] > GAP_GOAL else "yes")
            lines.append(f"{r.name:>10} {c:>6} | {u:>11.4f} {nominal:>10.4f} {viol:>10.4f} | {ref_s:>10} "
                         f"{up_s:>11} {lo_s:>11} | {goal:>14} {met:>6}")
    lines += ["", "δ (upper) stays <= 1 % from iteration: " + ", ".join(f"{r.name} {stays_within_goal(r)}"
                                                                         for r in results),
              "", "Reference (same directive and state):"]
    for r in results:
        lines.append(f"  {r.name}: {r.ref.note}")
        if r.skipped:
            lines.append(f"  {r.name}: batch run cut by the {r.skipped}")
        if r.trace is not None and r.trace.failures:
            lines.append(f"  {r.name}: {len(r.trace.failures)} node-solve failures in the batch run")
    lines += ["", "Notes: ready = validate + NCP + decomposition + index sets + instantiate_all (network state "
              "not counted); met c/w: cold/warm against the target (MISSED: not below it); cold clears the "
              "symbolic caches. "
              f"node solve = one solver.step in {PROBE_ITERATIONS} iterations of the per-node harness, median "
              "over nodes and iterations; iteration med = one synchronous iteration of that harness (all nodes' "
              "steps one after another plus measurements and message passing); node solves/it = the steps "
              "alone; batch it med = one iteration of run_batch (the same programs vectorized). U delivered "
              "= Σ log r̂_s with each rate scaled to what its links carry; U nominal = Σ log r_s of the set "
              "rates; violation = max load/capacity − 1 at that iteration. Generated swarms use a 10 bit/s "
              "rate floor (scenario_for)."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    """Run the benchmark, print and return its tables."""
    parser = argparse.ArgumentParser(prog="python -m decomposition.benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=integer(2, note="drones; 8 is s3"), nargs="+", default=[8, 100, 1000])
    parser.add_argument("--iterations", type=integer(1), nargs="+", default=[100, 500, 2000],
                        help="checkpoints of the batch run")
    parser.add_argument("--seed", type=integer(0, note="random seeds are non-negative"), default=0)
    parser.add_argument("--max-seconds", type=number(above=0, unit="s"), default=3600.0,
                        help="wall-time budget per size")
    parser.add_argument("--control-range-db", type=number(unit="dB"), default=CONTROL_RANGE_DB,
                        help="SNR at full power down to which a neighbor hears a control broadcast")
    args = parser.parse_args(argv)
    checkpoints = sorted(set(args.iterations))
    results = []
    for n in tqdm(args.sizes, desc="sizes", unit="size", file=sys.stderr):
        results.append(bench_size(n, checkpoints, args.seed, args.max_seconds, args.control_range_db))
    text = report(results, checkpoints, args.seed, args.control_range_db)
    print(text)
    return text


if __name__ == "__main__":
    main()
