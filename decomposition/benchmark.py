"""End-to-end benchmark of the Control Framework: readiness, node solve time, iteration time, optimality gap.

    python -m decomposition.benchmark [--sizes 8 100 1000] [--iterations 100 500 2000] [--seed 0]
                                      [--max-seconds 900]

One directive (max_log_rate over the physical and transport layers: fixed positions, min-hop
routes) on s3 (8 nodes) and on the generated grid swarms ``swarm(n)`` for the other sizes. Per size:

1. directive → every node program ready (validate, NCP, decomposition, index sets,
   ``instantiate_all``), timed by `decomposition.bench_compile.run_once` (*cold*: symbolic caches
   cleared; *warm*: best of 3 with them filled), beside the paper's < 3 s and our targets;
2. the per-node sub-problem solve time: every ``solver.step`` call timed, median over nodes and
   iterations;
3. one distributed iteration for all nodes (wall, median over iterations; the harness runs the
   nodes one after another on one core, so this is the sum of the node solves plus the harness);
4. the optimality gap δ = exp((U* − U)/S) − 1 (`runtime.gap_metric`) of the *delivered* objective
   (rates scaled to what the links carry) against `solve_centralized`, after each checkpoint.

Wall time per size is capped by ``--max-seconds``: the reference gets half of it (in a child
process, killed past its share; then δ is "n/a"); the distributed run gets the rest, and stops at
the largest checkpoint that fits (the later checkpoints print "n/a (budget)"). The reference's
SCALE point is a local (KKT) optimum; on its augmented-Lagrangian path (past ``LARGE_LINKS`` links
or after inaccurate Clarabel solves) it is a feasible point, a lower bound on U*, so δ is then a
lower bound too and printed with "≥".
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
from decomposition.compile import compile_directive
from decomposition.directive import Directive
from decomposition.reference import LARGE_LINKS, solve_centralized
from decomposition.roles import NodeRole
from decomposition.runtime import DistributedTrace, gap_metric, run_distributed
from decomposition.solvers import make_node_solver
from decomposition.solvers.base import NodeInputs, NodeSolution, NodeSolver
from decomposition.state import LinkSet, NetworkState
from swarm_env import scenarios
from swarm_env.scenario import Scenario

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))
PAPER_READY_S = 3.0  # Bertizzolo et al.: directive to deployed programs in < 3 s
READY_TARGET_S = {8: 0.1, 1000: 2.0}  # ours: < 100 ms at 8 nodes, < 2 s at 1000
GAP_GOAL = 0.01  # δ ≤ 1 % ...
GAP_GOAL_ITERATIONS = {8: 100, 100: 500, 1000: 2000}  # ... within this many iterations
REFERENCE_SHARE = 0.5  # of --max-seconds
BUDGET_MARGIN = 0.9  # of the time left, for the distributed run (its length is estimated from a probe)
PROBE_ITERATIONS = 3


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
    """What the benchmark keeps of `solve_centralized` (or why it has none)."""

    value: float | None
    method: str
    status: str
    wall_s: float
    lower_bound: bool = False  # the value is a feasible point's, not a (local) optimum

    @property
    def note(self) -> str:
        if self.value is None:
            return self.status
        kind = "feasible point: a lower bound on U*, so δ is a lower bound" if self.lower_bound else \
            "SCALE KKT point (local optimum)"
        return f"U* = {self.value:.4f} in {self.wall_s:.1f} s, {self.status}; {self.method}; {kind}"


def _reference_child(scenario: Scenario, state: NetworkState, conn) -> None:
    try:
        sol = solve_centralized(DIRECTIVE, scenario, state)
        conn.send(("ok", sol.value, sol.method, sol.status))
    except Exception as exc:  # reported as the reason for "n/a"
        conn.send(("error", None, type(exc).__name__, str(exc)[:200]))
    finally:
        conn.close()


def reference(scenario: Scenario, state: NetworkState, timeout_s: float) -> Reference:
    """`solve_centralized` in a child process, killed after ``timeout_s`` (tqdm shows the seconds)."""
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
        return Reference(None, "", f"n/a: the reference did not finish within {timeout_s:.0f} s (killed)", wall)
    kind, value, method, status = got
    if kind != "ok":
        return Reference(None, "", f"n/a: the reference raised {method}: {status}", wall)
    return Reference(float(value), method, status, wall, lower_bound="augmented Lagrangian" in method)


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
    trace: DistributedTrace | None = None
    skipped: str = ""  # why the distributed run did not reach every checkpoint


def ready_times(scenario: Scenario, state: NetworkState) -> tuple[float, float]:
    """Directive → all node programs ready, cold and warm (best of 3), via `bench_compile.run_once`."""
    with mock.patch.object(bench_compile, "DIRECTIVE", DIRECTIVE):
        cold, _ = bench_compile.run_once(scenario, state, cold=True)
        warm = min(bench_compile.run_once(scenario, state, cold=False)[0] for _ in range(3))
    return cold, warm


def distributed(scenario: Scenario, state: NetworkState, roles: Sequence[NodeRole], iterations: int, seed: int,
                sink: list[float], desc: str) -> DistributedTrace:
    """``run_distributed`` with every node's step timed into ``sink``, tqdm per iteration."""
    with tqdm(total=iterations, unit="it", desc=desc, leave=False, file=sys.stderr) as bar:
        solvers = [TimedSolver(make_node_solver(DIRECTIVE, role, scenario), sink,
                               (lambda: bar.update(1)) if i == 0 else None) for i, role in enumerate(roles)]
        return run_distributed(DIRECTIVE, scenario, state, roles, iterations=iterations, seed=seed, solvers=solvers)


def bench_size(n: int, checkpoints: Sequence[int], seed: int, max_seconds: float) -> SizeResult:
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
    want = max(checkpoints)
    probe_sink: list[float] = []
    probe = distributed(scenario, state, roles, min(PROBE_ITERATIONS, want), seed, probe_sink, f"probe {scenario.name}")
    per_iteration = float(np.median(probe.iteration_time_s))
    left = max_seconds - (time.perf_counter() - t_start)
    fits = int(BUDGET_MARGIN * left / per_iteration) if per_iteration > 0 else want
    run = min(want, fits)
    if run < want:
        result.skipped = (f"budget: {left:.0f} s left after compile, reference and probe, "
                          f"{per_iteration:.2f} s per iteration -> {max(run, 0)} of {want} iterations")
    if run < 1:  # nothing fits: report the probe's timings, no gaps
        result.iterations_run, result.node_solve_s, result.trace = 0, probe_sink, probe
        return result
    sink: list[float] = []
    result.trace = distributed(scenario, state, roles, run, seed, sink, f"distributed {scenario.name}")
    result.iterations_run, result.node_solve_s = run, sink
    return result


def _fmt_gap(delta: float, lower: bool) -> str:
    return ("≥ " if lower else "") + f"{100.0 * delta:.2f} %"


def first_within_goal(result: SizeResult) -> str:
    """The first iteration whose delivered δ ≤ 1 % (or why none is known)."""
    if result.ref.value is None or result.trace is None or result.iterations_run == 0:
        return "n/a"
    u = result.trace.delivered_objective[: result.iterations_run]
    deltas = np.array([gap_metric(float(x), result.ref.value, result.sessions) for x in u])
    hit = np.flatnonzero(deltas <= GAP_GOAL)
    return str(int(hit[0]) + 1) if hit.size else f"none in {result.iterations_run}"


def report(results: Sequence[SizeResult], checkpoints: Sequence[int], seed: int) -> str:
    """The benchmark's tables as text."""
    lines = [f"Directive: {DIRECTIVE.objective}, layers {'+'.join(DIRECTIVE.layers)} (fixed positions, "
             f"min-hop routes), seed {seed}", "",
             "(1) directive -> all node programs ready   (2) per-node sub-problem solve   "
             "(3) one distributed iteration, all nodes (sequential harness)"]
    head = (f"{'scenario':>10} {'nodes':>6} {'links':>6} {'sess':>5} | {'ready cold':>10} {'ready warm':>10} "
             f"{'paper':>6} {'target':>7} {'met c/w':>7} | {'node solve med':>14} | {'iteration med':>13} "
            f"{'node solves/it':>14} {'iters':>6}")
    lines += [head, "-" * len(head)]
    for r in results:
        target = READY_TARGET_S.get(r.nodes)
        met = "—" if target is None else "/".join(
            "yes" if t < target else "NO" for t in (r.ready_cold_s, r.ready_warm_s))
        solve = f"{1e3 * float(np.median(r.node_solve_s)):.3f} ms" if r.node_solve_s else "n/a"
        if r.trace is not None and r.trace.iterations:
            it_med = f"{1e3 * float(np.median(r.trace.iteration_time_s)):.1f} ms"
            sv_med = f"{1e3 * float(np.median(r.trace.solver_time_s)):.1f} ms"
        else:
            it_med = sv_med = "n/a"
        lines.append(f"{r.name:>10} {r.nodes:>6} {r.links:>6} {r.sessions:>5} | {r.ready_cold_s:>8.3f} s "
                     f"{r.ready_warm_s:>8.3f} s {'< 3 s':>6} {'—' if target is None else f'< {target:g} s':>7} "
                     f"{met:>7} | {solve:>14} | {it_med:>13} {sv_med:>14} {r.iterations_run:>6}")
    lines += ["", "(4) optimality gap δ = exp((U* − U)/S) − 1 of the delivered objective "
              f"(goal ≤ {100 * GAP_GOAL:g} % at 8 nodes in ≤ 100 iterations, 100 in ≤ 500, 1000 in ≤ 2000)"]
    head = (f"{'scenario':>10} {'iters':>6} | {'U delivered':>11} {'U nominal':>10} {'violation':>10} | "
            f"{'U* (ref)':>10} {'δ':>12} | {'goal':>14} {'met':>4}")
    lines += [head, "-" * len(head)]
    for r in results:
        goal_it = GAP_GOAL_ITERATIONS.get(r.nodes)
        rows = list(checkpoints)
        if 0 < r.iterations_run < rows[-1] and r.iterations_run not in rows:  # the last iteration the budget allowed
            rows = sorted([*rows, r.iterations_run])
        for c in rows:
            goal = "—" if goal_it is None or c != goal_it else f"≤ 1 % by {goal_it}"
            if r.trace is None or c > r.iterations_run:
                lines.append(f"{r.name:>10} {c:>6} | {'n/a (budget)':>11} {'':>10} {'':>10} | "
                             f"{'' if r.ref.value is None else f'{r.ref.value:.4f}':>10} {'n/a':>12} | "
                             f"{goal:>14} {'n/a' if goal != '—' else '—':>4}")
                continue
            u, nominal, viol = (float(a[c - 1]) for a in (r.trace.delivered_objective, r.trace.objective,
                                                            r.trace.violation))
            if r.ref.value is None:
                ref_s, gap_s, met = "n/a", "n/a", "n/a" if goal != "—" else "—"
            else:
                delta = gap_metric(u, r.ref.value, r.sessions)
                ref_s, gap_s = f"{r.ref.value:.4f}", _fmt_gap(delta, r.ref.lower_bound)
                met = "—" if goal == "—" else ("yes" if delta <= GAP_GOAL else "NO")
            lines.append(f"{r.name:>10} {c:>6} | {u:>11.4f} {nominal:>10.4f} {viol:>10.4f} | {ref_s:>10} "
                         f"{gap_s:>12} | {goal:>14} {met:>4}")
    lines += ["", "first iteration with δ ≤ 1 %: " + ", ".join(f"{r.name} {first_within_goal(r)}" for r in results),
              "", "Reference (solve_centralized, same directive and state):"]
    for r in results:
        lines.append(f"  {r.name}: {r.ref.note}")
        if r.skipped:
            lines.append(f"  {r.name}: distributed run cut by the {r.skipped}")
        if r.trace is not None and r.trace.failures:
            lines.append(f"  {r.name}: {len(r.trace.failures)} node-solve failures in the distributed run")
    lines += ["", "Notes: ready = validate + NCP + decomposition + index sets + instantiate_all (network state "
              "not counted); met c/w: cold/warm against the target; cold clears the symbolic caches. "
              "node solve = one solver.step, median over nodes "
              "and iterations. iteration = one synchronous iteration of the harness (all nodes' steps one "
              "after another plus measurements and message passing), median; node solves/it = the steps "
              "alone. U delivered = Σ log r̂_s with each rate scaled to what its links carry; U nominal = "
              "Σ log r_s of the set rates, violation = max load/capacity − 1 at that iteration. "
              f"Past {LARGE_LINKS} links the reference takes its augmented-Lagrangian path."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    """Run the benchmark, print and return its tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 100, 1000])
    parser.add_argument("--iterations", type=int, nargs="+", default=[100, 500, 2000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-seconds", type=float, default=900.0, help="wall-time budget per size")
    args = parser.parse_args(argv)
    checkpoints = sorted(set(args.iterations))
    if checkpoints[0] < 1 or not math.isfinite(args.max_seconds) or args.max_seconds <= 0:
        parser.error("iterations must be >= 1 and --max-seconds a positive number")
    results = []
    for n in tqdm(args.sizes, desc="sizes", unit="size", file=sys.stderr):
        results.append(bench_size(n, checkpoints, args.seed, args.max_seconds))
    text = report(results, checkpoints, args.seed)
    print(text)
    return text


if __name__ == "__main__":
    main()
