"""The report's ranking and gap to the true-world reference, on hand-made runs and references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments import ranking
from experiments.reference_gap import floored_log_rate, shortfall
from swarm_env.network.rate_region import best_rates


def test_floor_and_shortfall_by_hand():
    assert floored_log_rate([125e3, 0.0]) == pytest.approx(math.log(125) + math.log(0.001))
    # δ = exp((U_ref - U)/S) - 1: half the geometric-mean rate is a 100 % shortfall
    assert shortfall(2 * math.log(250), 2 * math.log(125), 2) == pytest.approx(1.0)
    assert math.isnan(shortfall(-math.inf, 0.0, 2))


def _run(seed, r0, r1):
    return {"seed": seed, "num_sessions": 2, "session0_throughput_bps": r0, "session1_throughput_bps": r1,
            "min_session_throughput_bps": min(r0, r1), "throughput_bps": r0 + r1,
            "jain_fairness": (r0 + r1) ** 2 / (2 * (r0**2 + r1**2))}


def test_rows_rank_schemes_and_pair_them_by_seed():
    groups = {("x", "swarmcontrol"): [_run(0, 100e3, 100e3), _run(1, 50e3, 50e3)],
              ("x", "best_response"): [_run(0, 200e3, 200e3), _run(1, 100e3, 100e3)]}
    refs = {f"x/{s}": {"utility": 2 * math.log(200), "min_session_bps": 200e3, "sum_bps": 400e3} for s in (0, 1)}
    lines = ranking.rank(ranking.LOG_RATE, "x", ["swarmcontrol", "best_response"], groups, refs, "swarmcontrol")
    assert [(r.rank, r.scheme) for r in lines] == [(1, "best_response"), (2, "swarmcontrol")]  # by mean Σ ln r
    # SC vs best_response on each seed: 2·ln 2 lower, exactly
    assert lines[0].paired.differences == pytest.approx((-2 * math.log(2),) * 2)
    assert lines[1].paired is None
    # SC's shortfall: 100 % on seed 0, 300 % on seed 1 -> mean 200 %
    assert lines[1].gap.mean == pytest.approx(2.0)
    rows = ranking.ranking_rows("x", ["swarmcontrol", "best_response"], groups, refs, "swarmcontrol")
    by = {(r[0], r[2]): r for r in rows}
    assert by[(ranking.LOG_RATE.label, "swarmcontrol")][5].startswith("200 %")
    assert by[(ranking.LOG_RATE.label, "best_response")][6].startswith(f"{-2 * math.log(2):.2f}")
    # sum throughput: SC gets 200 and 100 kbit/s of the reference's 400 -> shortfall 50 % and 75 %
    assert by[(ranking.SUM.label, "swarmcontrol")][4:6] == ["400.0", "62 % [50, 75]"]
    assert by[(ranking.SUM.label, "best_response")][6].startswith("-150.0 [-200.0, -100.0]")
    assert by[(ranking.JAIN.label, "swarmcontrol")][1] == "1"  # equal shown means share a rank
    assert by[(ranking.JAIN.label, "best_response")][1] == "1"
    assert by[(ranking.JAIN.label, "swarmcontrol")][5] == "— (no reference)"


def test_a_scenario_outside_the_fdm_world_is_ranked_without_a_reference():
    groups = {("y", "swarmcontrol"): [_run(0, 100e3, 0.0)], ("y", "no_control"): [_run(0, 10e3, 10e3)]}
    rows = ranking.ranking_rows("y", ["swarmcontrol", "no_control"], groups, {}, "swarmcontrol")
    log_rate = [r for r in rows if r[0] == ranking.LOG_RATE.label]
    # a starved session is floored at 1 bit/s: ln 100 + ln 0.001 against 2·ln 10
    assert [r[2] for r in log_rate] == ["no_control", "swarmcontrol"]
    assert log_rate[1][3] == f"{math.log(100) + math.log(0.001):.2f}"
    assert all(r[4] == "—" and r[5] in ("—", "— (no reference)") for r in rows)


def test_the_margin_to_separate_is_ten_percent():
    assert ranking.separation_margin(ranking.SUM, 2, 400e3, [1.0, 2.0]) == pytest.approx(40e3)
    assert ranking.separation_margin(ranking.SUM, 2, None, [100e3, 50e3]) == pytest.approx(10e3)
    # Σ ln r: every session 10 % faster, whatever the reference
    assert ranking.separation_margin(ranking.LOG_RATE, 3, 9.0, []) == pytest.approx(3 * math.log(1.1))


def test_sum_rate_starves_a_dead_session_and_serves_the_other():
    paths = ((0, 2, 3), (1, 2, 3))
    goodput = {(0, 2): 200e3, (1, 2): 0.0, (2, 3): 240e3}
    lo, hi = np.array([1e3, 1e3]), np.array([250e3, 250e3])
    total, rates = best_rates(paths, goodput, lo, hi, "sum_rate")
    assert rates.tolist() == pytest.approx([200e3, 0.0])  # S1's radio is its bottleneck
    assert total == pytest.approx(200e3)
    value, _ = best_rates(paths, goodput, lo, hi, "log_rate")
    assert value == -math.inf


def test_a_seed_without_a_candidate_route_is_left_out_and_named(tmp_path, monkeypatch):
    """A draw whose shadowing leaves a session without any candidate route has no reference: it is
    cached as unavailable (not a crash), and the gap table uses only the seeds that have one."""
    import json

    from decomposition.reference import true_world
    from experiments import reference_gap

    real = true_world.true_world_reference

    def fake(scenario, seed, **options):
        if seed == 1:
            raise true_world.NoCandidateRouteError(f"scenario {scenario.name!r}, seed 1: no route")
        return real(scenario, seed, **options)

    monkeypatch.setattr(true_world, "true_world_reference", fake)
    refs = reference_gap.references(["toy_fdm"], [0, 1], False, tmp_path)
    assert "utility" in refs["toy_fdm/0"] and "unavailable" in refs["toy_fdm/1"]
    assert json.loads((tmp_path / reference_gap.CACHE_NAME).read_text())["toy_fdm/1"]["unavailable"]
    groups = {("toy_fdm", "swarmcontrol"): [_run(0, 100e3, 100e3), _run(1, 100e3, 100e3)]}
    lines = ranking.rank(ranking.LOG_RATE, "toy_fdm", ["swarmcontrol"], groups, refs, "swarmcontrol")
    # the gap uses seed 0 only: the reference's own value there against 2·ln(100)
    ref0 = refs["toy_fdm/0"]["utility"]
    assert lines[0].gap.n == 1
    assert lines[0].gap.mean == pytest.approx(shortfall(ref0, 2 * math.log(100), 2))
