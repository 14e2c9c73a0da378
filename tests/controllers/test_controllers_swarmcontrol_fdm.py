"""SwarmControl in the FDM world: one discrete change at a time, the MAC layer's band requests, the
loop rules for next-hop candidates — checked on protocol events and hand-set state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.swarmcontrol import TURN_STEPS, SwarmControlPolicy


def _run(name: str, periods: int, **options):
    # the per-node discrete steps, not the joint plan that replaces them by default (its own tests:
    # test_controllers_cross_layer_plan.py)
    options.setdefault("planning", "off")
    sc = swarm_env.scenarios.get(name)
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=periods, message_size=64)
    policies = controllers.make_policies("swarmcontrol", env, scenario=sc, **options)
    trace = controllers.run_episode(env, policies, seed=0)
    env.close()
    return sc, trace


def test_discrete_choices_change_one_node_at_a_time_on_its_turn():
    sc, trace = _run("s3_fdm", 40)
    n = sc.num_nodes
    changed_any = 0
    for t in range(1, len(trace.actions)):
        before, now = trace.actions[t - 1], trace.actions[t]
        movers = [a for a in now if not np.array_equal(now[a]["next_hop"], before[a]["next_hop"])
                  or int(now[a]["sub_band"]) != int(before[a]["sub_band"])]
        assert len(movers) <= 1, (t, movers)
        for a in movers:  # only at that node's turn
            assert t % TURN_STEPS == 0 and (t // TURN_STEPS) % n == sc.index_of(a), (t, a)
        changed_any += len(movers)
    assert changed_any > 0  # the run did make discrete changes


def test_the_mac_layer_asks_for_bands_and_the_plan_never_shares_an_in_link_band():
    sc, trace = _run("s1_fdm", 30)
    asked = {int(act["sub_band"]) for step in trace.actions for act in step.values()}
    assert asked - {sc.channel.num_channels}  # some node asked for a band, not only the rule
    for snap in trace.snapshots:
        receivers: dict[int, list[int]] = {}
        for path in snap.paths:
            for a, b in itertools.pairwise(path) if path else ():
                receivers.setdefault(b, []).append(a)
        for txs in receivers.values():
            bands = [int(snap.channel[i]) for i in set(txs)]
            assert len(bands) == len(set(bands))


@pytest.mark.parametrize(("rule", "expected"), [("hops", False), ("distance", True)])
def test_a_farther_neighbor_qualifies_only_under_the_distance_rule(rule, expected):
    policy = SwarmControlPolicy(scenario="s1_fdm", loop_rule=rule)
    policy._advertised = np.array([0.5, -1.0])
    heard = {3: np.array([3.0, 1.0])}  # neighbor 3: three hops from session 0's destination
    hop_count = np.array([2.0, 2.0])  # this node: two hops
    # neighbor 3 advertises 0.3 s < this node's 0.5 s: DUAL's feasibility condition holds
    assert policy._feasible(0, 3, heard, hop_count, downstream=0.3) is expected
    # a neighbor whose distance is not below this node's is never feasible that way
    assert policy._feasible(0, 3, heard, hop_count, downstream=0.5) is False
    # one hop closer always qualifies
    assert policy._feasible(1, 3, heard, hop_count, downstream=9.0) is True


def test_unknown_schedule_and_loop_rule_are_refused():
    with pytest.raises(ValueError, match="discrete_schedule: got 'often'"):
        SwarmControlPolicy(scenario="s1_fdm", discrete_schedule="often")
    with pytest.raises(ValueError, match="loop_rule: got 'any'"):
        SwarmControlPolicy(scenario="s1_fdm", loop_rule="any")


def test_on_fixed_routes_the_rates_settle_at_the_shared_relays_proportional_fair_point():
    """toy_fdm, routes kept (directive without the network layer): both sessions cross relay C, whose
    one radio is the bottleneck. The best rates for the goodputs the world delivers (an independent
    exact solve, `rate_region.best_rates`) split C's airtime; SwarmControl's last 20 periods deliver
    each session at least 95 % of them (with 2 packets kept queued the rates cycled, 102 of 125)."""
    from decomposition.directive import Directive
    from swarm_env.network.rate_region import best_rates

    directive = Directive(objective="max_log_rate", layers=("mac", "physical", "transport"))
    sc, trace = _run("toy_fdm", 80, directive=directive)
    last = trace.snapshots[-1]
    paths = [tuple(p) for p in last.paths]
    goodput = {(a, b): float(last.goodput_bps[a, b]) for p in paths for a, b in itertools.pairwise(p)}
    lo = np.array([s.min_rate_bps for s in sc.sessions])
    hi = np.array([s.max_rate_bps for s in sc.sessions])
    _, optimum = best_rates(paths, goodput, lo, hi, "log_rate")
    delivered = trace.throughput_bps()[-20:].mean(axis=0)
    assert optimum == pytest.approx([125e3, 125e3], rel=0.01)
    assert np.all(delivered >= 0.95 * optimum), (delivered, optimum)
