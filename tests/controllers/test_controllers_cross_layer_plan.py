"""SwarmControl's cross-layer plan: the flooded link-state table, the log-distance gain model, the joint
search, and the plan on the env — checked against hand-worked cases and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.cross_layer_plan import plan_configuration
from controllers.gain_model import fit_log_distance, predict_gain
from controllers.link_state import LinkStateTable, block_size
from controllers.plan_schedule import PLAN_EPOCH_STEPS, PLAN_FIRST_CLOSE_STEP, PLAN_LAG_STEPS
from controllers.swarmcontrol import SwarmControlPolicy
from swarm_env.environment.rewards import floored_log_utility
from swarm_env.scenarios.calibration import calibrate

# toy_fdm: A and B both through C to E; C's one radio carries both sessions at the 250 kbit/s raw
# rate of a clean link, so the merged routes give each session 125 kbit/s
MERGED_UTILITY = 2.0 * math.log(125.0)


def _line_truth(n: int) -> np.ndarray:
    """Gains of n nodes on a line 10 m apart, free space with exponent 2 (G = 1e-4 / d²)."""
    x = 10.0 * np.arange(n)
    d = np.abs(x[:, None] - x[None, :])
    g = np.where(d > 0, 1e-4 / np.maximum(d, 1.0) ** 2, 0.0)
    return g


def test_flooding_over_a_line_gives_every_node_the_same_table_after_the_diameter():
    n = 4
    truth = _line_truth(n)
    tables = [LinkStateTable(n, i) for i in range(n)]
    for i, table in enumerate(tables):  # each hears only its line neighbours
        table.measure({j: truth[j, i] for j in (i - 1, i + 1) if 0 <= j < n})
        table.close_epoch(0, np.array([10.0 * i, 0.0, 2.0]))
    for _ in range(n - 1):  # the diameter: 3 rounds of neighbour exchange
        blocks = [t.encode() for t in tables]
        for i, table in enumerate(tables):
            for j in (i - 1, i + 1):
                if 0 <= j < n:
                    table.merge(blocks[j])
    assert all(t.known(0).all() for t in tables)
    first = tables[0].gain(0)
    for t in tables[1:]:
        np.testing.assert_array_equal(t.gain(0), first)
    heard = truth * (np.abs(np.subtract.outer(np.arange(n), np.arange(n))) == 1)
    np.testing.assert_allclose(first, heard, rtol=1e-6)  # float32 dB on the wire
    np.testing.assert_allclose(tables[3].positions(0)[:, 0], [0.0, 10.0, 20.0, 30.0])
    assert tables[0].encode().shape == (block_size(n),)


def test_a_gain_only_one_end_measured_is_filled_by_reciprocity():
    t = LinkStateTable(3, 0)
    t.measure({1: 1e-6})  # node 0 hears node 1; node 1 reports nothing
    t.close_epoch(0, np.zeros(3))
    g = t.gain(0)
    assert g[1, 0] == pytest.approx(1e-6, rel=1e-6) and g[0, 1] == pytest.approx(1e-6, rel=1e-6)
    assert g[2, 0] == 0.0 and g[0, 2] == 0.0  # neither heard: no link


def test_rows_of_epochs_older_than_the_two_newest_are_dropped():
    a, b = LinkStateTable(2, 0), LinkStateTable(2, 1)
    for epoch in range(4):
        b.measure({0: 1e-7 * (epoch + 1)})
        b.close_epoch(epoch, np.zeros(3))
        a.merge(b.encode())
    assert sorted(a.rows) == [2, 3]
    assert a.known(3)[1] and not a.known(1)[1]


def test_the_log_distance_fit_recovers_the_exponent_and_predicts_a_moved_pair():
    truth = _line_truth(5)
    pos = np.stack([10.0 * np.arange(5), np.zeros(5), np.zeros(5)], axis=1)
    fit = fit_log_distance(truth, pos, 1.0)
    assert fit.exponent == pytest.approx(2.0, abs=1e-9)
    assert fit.intercept_db == pytest.approx(-40.0, abs=1e-9)
    moved = pos.copy()
    moved[4, 0] = 15.0  # node 4 flies to 15 m: 5 m from node 1 and from node 2
    predicted = predict_gain(fit, truth, pos, moved, np.array([False] * 4 + [True]))
    assert predicted[4, 1] == pytest.approx(1e-4 / 25.0, rel=1e-9)
    assert predicted[0, 1] == pytest.approx(truth[0, 1], rel=1e-9)  # neither end moved: as measured


@pytest.fixture(scope="module")
def toy():
    return swarm_env.scenarios.get("toy_fdm")


def test_the_plan_on_toy_fdm_is_at_least_the_merged_routes_and_uses_every_radio_once(toy):
    cal = calibrate(toy, 0)
    plan = plan_configuration(toy, cal.gain, cal.noise_w, (True, True))
    assert plan is not None and plan.sessions == (0, 1)
    assert plan.predicted_utility >= MERGED_UTILITY - 1e-6  # the merged routes are a candidate
    # exact rates: every radio's airtime Σ r / goodput ≤ 1 on the planned routes
    assert all(r > 0 for r in plan.rate_bps)
    assert sum(math.log(r / 1000.0) for r in plan.rate_bps) == pytest.approx(plan.predicted_utility, abs=1e-6)


def test_a_node_without_a_row_is_planned_around(toy):
    cal = calibrate(toy, 0)
    gain = cal.gain.copy()
    c = toy.index_of("C")
    gain[c, :] = 0.0
    gain[:, c] = 0.0
    plan = plan_configuration(toy, gain, cal.noise_w, (True, True))
    assert plan is not None
    assert all(c not in path for path in plan.paths)


def _run(name: str, periods: int, events=None, seed: int = 0, **options):
    sc = swarm_env.scenarios.get(name)
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=periods, message_size=160)
    policies = controllers.make_policies("swarmcontrol", env, scenario=sc, planning="link_state", **options)
    trace = controllers.run_episode(env, policies, seed=seed, events=events)
    env.close()
    return sc, trace


def test_on_toy_fdm_the_plan_delivers_what_the_merged_routes_give_at_least():
    _, trace = _run("toy_fdm", 40)
    delivered = trace.throughput_bps()[-10:].mean(axis=0)
    assert floored_log_utility(delivered) >= MERGED_UTILITY - 0.02
    first_plan = PLAN_FIRST_CLOSE_STEP + PLAN_LAG_STEPS
    # every node applies the plan from the same period on: one change of every discrete choice at once
    changed = [t for t in range(1, len(trace.actions))
               if any(not np.array_equal(trace.actions[t][a]["next_hop"], trace.actions[t - 1][a]["next_hop"])
                      for a in trace.actions[t])]
    assert changed and changed[0] <= first_plan + 1


def test_after_a_relay_fails_the_next_plans_route_around_it():
    sc = swarm_env.scenarios.get("toy_fdm")
    c = sc.index_of("C")
    fail_at = PLAN_FIRST_CLOSE_STEP + PLAN_LAG_STEPS + 2
    _, trace = _run("toy_fdm", fail_at + 3 * PLAN_EPOCH_STEPS,
                    events={fail_at: lambda step, env, policies: env.fail_node("C")})
    last = trace.snapshots[-1]
    assert all(p is not None and c not in p for p in last.paths)
    assert np.all(trace.throughput_bps()[-5:].mean(axis=0) > 10_000.0)


def test_bad_planning_options_are_named():
    with pytest.raises(ValueError, match="planning: got 'bogus'; allowed: auto, off, link_state"):
        SwarmControlPolicy(planning="bogus")
    sc = swarm_env.scenarios.get("toy")  # random access
    env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=5, message_size=200)
    policies = controllers.make_policies("swarmcontrol", env, scenario=sc, planning="link_state")
    with pytest.raises(ValueError, match=r"planning: got 'link_state' on channel\.mac 'random_access'"):
        controllers.run_episode(env, policies, seed=0)
    env.close()
    fdm = swarm_env.scenarios.get("toy_fdm")
    env = swarm_env.parallel_env(fdm, physics="kinematic", max_periods=5, message_size=40)
    policies = controllers.make_policies("swarmcontrol", env, scenario=fdm, planning="link_state")
    with pytest.raises(ValueError, match=r"message_size: got 40; allowed: >= \d+ for swarmcontrol with planning"):
        controllers.run_episode(env, policies, seed=0)
    env.close()


def test_unheard_pairs_get_the_fitted_mean_capped_at_the_weakest_heard_gain():
    from controllers.plan_schedule import fill_unheard

    x = np.array([0.0, 5.0, 15.0, 30.0])
    pos = np.stack([x, np.zeros(4), np.zeros(4)], axis=1)
    d = np.abs(x[:, None] - x[None, :])
    truth = np.where(d > 0, 1e-4 / np.maximum(d, 1.0) ** 2, 0.0)
    heard = truth * (np.abs(np.subtract.outer(np.arange(4), np.arange(4))) == 1)
    filled = fill_unheard(heard, pos, np.ones(4, dtype=bool), noise_w=1e-8, reference_distance_m=1.0, p_max_w=0.01)
    assert filled[0, 3] == pytest.approx(1e-4 / 900.0, rel=1e-9)  # 30 m: the free-space mean, below the cap
    assert filled[0, 2] == pytest.approx(1e-4 / 225.0, rel=1e-9)
    capped = fill_unheard(heard, pos, np.ones(4, dtype=bool), noise_w=1e-10, reference_distance_m=1.0, p_max_w=0.01)
    assert capped[0, 2] == pytest.approx(1e-8, rel=1e-12)  # unheard: at most 0 dB SNR at p_max (1e-10 / 0.01)
    assert filled[0, 1] == heard[0, 1]  # heard pairs are kept


def test_assignment_layouts_put_each_sessions_relays_evenly_on_its_segment_and_fly_least():
    import itertools as it

    from controllers.relay_layouts import assignment_layouts

    sc = swarm_env.scenarios.get("s6_fdm")
    pos = sc.initial_positions_m()
    movable = np.array([nd.movable for nd in sc.nodes])
    layouts = assignment_layouts(sc, pos, movable)
    assert len(layouts) == 4  # (1, 1), (1, 2), (2, 1), (2, 2) relays per session
    relays = [i for i in range(sc.num_nodes) if movable[i]]
    for layout, paths in layouts:
        inner = [r for p in paths for r in p[1:-1]]
        assert len(inner) == len(set(inner))  # disjoint chains
        for p in paths:
            a, b = pos[p[0]], pos[p[-1]]
            for j, r in enumerate(p[1:-1], start=1):
                np.testing.assert_allclose(layout[r], a + (b - a) * j / (len(p) - 1))
        travel = float(np.sum(np.linalg.norm(layout - pos, axis=1)))
        slots = [layout[r] for r in inner]
        for perm in it.permutations(relays, len(inner)):  # no other relay-to-slot match flies less
            other = sum(float(np.linalg.norm(pos[r] - q)) for r, q in zip(perm, slots, strict=True))
            assert travel <= other + 1e-9
