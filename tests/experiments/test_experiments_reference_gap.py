"""The report's gap to the true-world reference, on hand-made runs and references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.reference_gap import floored_log_rate, gap_rows, shortfall
from swarm_env.network.rate_region import best_rates


def test_floor_and_shortfall_by_hand():
    assert floored_log_rate([125e3, 0.0]) == pytest.approx(math.log(125) + math.log(0.001))
    # δ = exp((U_ref - U)/S) - 1: half the geometric-mean rate is a 100 % shortfall
    assert shortfall(2 * math.log(250), 2 * math.log(125), 2) == pytest.approx(1.0)
    assert math.isnan(shortfall(-math.inf, 0.0, 2))


def _run(seed, r0, r1):
    return {"seed": seed, "num_sessions": 2, "session0_throughput_bps": r0, "session1_throughput_bps": r1,
            "min_session_throughput_bps": min(r0, r1), "throughput_bps": r0 + r1}


def test_rows_rank_schemes_and_pair_them_by_seed():
    groups = {("x", "swarmcontrol"): [_run(0, 100e3, 100e3), _run(1, 50e3, 50e3)],
              ("x", "best_response"): [_run(0, 200e3, 200e3), _run(1, 100e3, 100e3)]}
    refs = {f"x/{s}": {"utility": 2 * math.log(200), "min_session_bps": 200e3, "sum_bps": 400e3} for s in (0, 1)}
    rows = gap_rows(["x"], ["swarmcontrol", "best_response"], groups, refs)
    assert [r[2] for r in rows] == ["best_response", "swarmcontrol"]  # ranked by mean Σ ln r
    # best_response vs SC on each seed: 2·ln 2 higher, exactly
    assert rows[0][7].startswith(f"{2 * math.log(2):.2f}")
    # SC's shortfall: 100 % on seed 0, 300 % on seed 1 -> mean 200 %
    assert rows[1][4].startswith("200 %")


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
    runs = {("toy_fdm", "swarmcontrol"): [{"seed": s, "num_sessions": 2, "session0_throughput_bps": 1e5,
                                           "session1_throughput_bps": 1e5, "min_session_throughput_bps": 1e5,
                                           "throughput_bps": 2e5} for s in (0, 1)]}
    rows = reference_gap.gap_rows(["toy_fdm"], ["swarmcontrol"], runs, refs)
    assert len(rows) == 1 and rows[0][3].startswith("9.21")  # 2·ln(100): seed 0 only
