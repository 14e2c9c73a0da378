"""The verdict rule and the seeds a paired comparison needs, on hand-worked numbers (no simulation)."""

from __future__ import annotations

import math

import pytest

from experiments import ranking, verdict
from experiments.stats import Estimate
from experiments.verdict import (
    AHEAD,
    BEHIND,
    NOT,
    PARTLY,
    REPRODUCED,
    TIE,
    UNDECIDED,
    UNRESOLVED,
    decide,
    seeds_needed,
    standing,
)


def test_seeds_needed_by_hand():
    # n = floor((1.96 sd / target)^2) + 1: (1.96 / 0.5)^2 = 15.37 -> 16
    assert seeds_needed(1.0, 0.5) == 16
    # (1.96 · 2 / 0.1)^2 = 1536.6 -> 1537
    assert seeds_needed(2.0, 0.1) == 1537
    # (1.96)^2 = 3.84 -> 4, just above the minimum of 3
    assert seeds_needed(1.0, 1.0) == 4
    # at 90 %: z = 1.645, (1.645 / 0.5)^2 = 10.8 -> 11
    assert seeds_needed(1.0, 0.5, confidence=0.90) == 11
    # no spread, or a large target: the minimum of 3
    assert seeds_needed(0.0, 1.0) == 3
    assert seeds_needed(0.1, 10.0) == 3
    assert seeds_needed(1.0, 0.5, minimum=20) == 20
    # undefined: no SD (one seed), or nothing to separate
    assert seeds_needed(math.nan, 1.0) is None
    assert seeds_needed(1.0, 0.0) is None
    assert seeds_needed(1.0, math.nan) is None


@pytest.mark.parametrize(("sd", "target"), [(1.0, 0.5), (3.7, 0.19), (56.2, 25.0), (0.4, 0.05)])
def test_seeds_needed_is_the_fewest_that_separate(sd, target):
    z = 1.959963984540054
    n = seeds_needed(sd, target)
    assert z * sd / math.sqrt(n) < target
    assert n == 3 or z * sd / math.sqrt(n - 1) >= target


def _est(low, high, n=3):
    return Estimate((low + high) / 2, low, high, n)


def test_standing_from_the_interval_and_the_margin():
    assert standing(_est(1.0, 5.0), 2.0) == AHEAD
    assert standing(_est(-5.0, -1.0), 2.0) == BEHIND
    assert standing(_est(-1.0, 1.5), 2.0) == TIE  # contains 0, inside (-2, 2)
    assert standing(_est(0.0, 0.0), 2.0) == TIE  # identical runs on every seed
    assert standing(_est(-1.0, 3.0), 2.0) == UNRESOLVED  # contains 0 and reaches past +2
    assert standing(_est(-2.0, 1.0), 2.0) == UNRESOLVED  # reaches -2
    assert standing(_est(0.0, 1.0), 2.0) == TIE  # a low of exactly 0 is not above 0
    assert standing(Estimate(4.0, math.nan, math.nan, 1), 2.0) == UNRESOLVED  # one seed: no interval


def test_decide_the_rule():
    # ahead of every baseline: the gain decides between reproduced and partly (half the paper's: 26 %)
    assert decide([AHEAD, AHEAD], 26.0, 52.0) == REPRODUCED
    assert decide([AHEAD, AHEAD], 25.9, 52.0) == PARTLY
    assert decide([AHEAD, AHEAD], math.inf, 52.0) == REPRODUCED
    # ahead of some only: partly, whatever the gain
    assert decide([AHEAD, BEHIND], 300.0, 52.0) == PARTLY
    assert decide([AHEAD, TIE], 300.0, 52.0) == PARTLY
    # ahead of none
    assert decide([TIE, BEHIND], 0.0, 52.0) == NOT
    assert decide([BEHIND], -50.0, 52.0) == NOT
    # any unresolved comparison leaves the claim undecided, even beside a clear loss
    assert decide([AHEAD, UNRESOLVED], 100.0, 52.0) == UNDECIDED
    assert decide([BEHIND, UNRESOLVED], -50.0, 52.0) == UNDECIDED
    assert decide([], 0.0, 52.0) == UNDECIDED


def _comparison(label, diffs, margin):
    pair = ranking.paired({"swarmcontrol": dict(enumerate(diffs)), label: dict.fromkeys(range(len(diffs)), 0.0)},
                          label, "swarmcontrol")
    return verdict.Comparison(label, pair, margin)


def test_judge_names_the_scheme_that_ties_or_wins_with_its_difference():
    ahead = _comparison("no_control", [40e3, 50e3, 60e3], 10e3)
    wins = _comparison("best_response", [-30e3, -20e3, -10e3], 10e3)
    outcome, reason = verdict.judge([ahead, wins], -10.0, 52.0, "best_response")
    assert outcome == PARTLY
    assert "best_response wins (SC − best_response = -20.0 [-30.0, -10.0] kbit/s)" in reason
    assert "no_control (SC − no_control = 50.0 [40.0, 60.0] kbit/s)" in reason
    ties = _comparison("best_response", [-1e3, 0.0, 2e3], 10e3)
    outcome, reason = verdict.judge([ties], 0.0, 52.0, "best_response")
    assert outcome == NOT and "best_response ties" in reason and "inside ±10.0 kbit/s" in reason


def test_judge_undecided_says_with_how_many_seeds_and_what_would_decide():
    wide = _comparison("best_response", [-40e3, 10e3, 60e3], 10e3)
    outcome, reason = verdict.judge([wide], 5.0, 52.0, "best_response")
    assert outcome == "undecided with 3 seeds"
    n = seeds_needed(wide.paired.sd, 10e3)
    assert n > 3 and f"about {n} seeds would separate a difference of 10.0 kbit/s" in reason


def test_judge_reproduced_and_partly_give_the_gain_beside_half_the_paper():
    comps = [_comparison("best_response", [40e3, 50e3, 60e3], 10e3)]
    outcome, reason = verdict.judge(comps, 60.0, 52.0, "best_response")
    assert outcome == REPRODUCED and "60 %, at least half the paper's 52 % (26 %)" in reason
    outcome, reason = verdict.judge(comps, 20.0, 52.0, "best_response")
    assert outcome == PARTLY and "20 %, under half the paper's 52 % (26 %)" in reason


def _run(seed, total, starved=False):
    r = (total, 0.0) if starved else (total / 2, total / 2)
    return {"seed": seed, "num_sessions": 2, "session0_throughput_bps": r[0], "session1_throughput_bps": r[1],
            "min_session_throughput_bps": min(r), "throughput_bps": total, "jain_fairness": 1.0}


def test_claim_verdicts_on_hand_built_runs():
    # s1 (the paper: +52 % over BR/NC): SC 150, 160, 170 kbit/s; BR 100 on each seed; NC 50; JOTP ties SC
    groups = {("s1", "swarmcontrol"): [_run(s, 150e3 + 10e3 * s) for s in range(3)],
              ("s1", "best_response"): [_run(s, 100e3) for s in range(3)],
              ("s1", "no_control"): [_run(s, 50e3) for s in range(3)],
              ("s1", "jotp"): [_run(s, 150e3 + 10e3 * s) for s in range(3)]}
    schemes = ["swarmcontrol", "best_response", "jotp", "no_control"]
    (v,) = verdict.claim_verdicts(["s1"], schemes, groups, {})
    assert v.outcome == REPRODUCED  # gain 60 % over best_response >= 26 %
    assert v.measured_on == "s1, 3 seeds"
    assert "its gain over the second best (best_response) is 60 %" in v.reason
    assert "Not a baseline of the claim: SC − jotp = 0.0 [0.0, 0.0] kbit/s (SC ties jotp)" in v.reason
    # the same runs under s4's name: no scheme-comparison claim there
    assert verdict.claim_verdicts(["s4"], schemes, {("s4", k[1]): g for k, g in groups.items()}, {}) == []


def test_the_abstract_mean_pools_s5_and_s6():
    groups = {}
    for sc, sc_total in (("s5", 190e3), ("s6", 330e3)):
        groups[(sc, "swarmcontrol")] = [_run(s, sc_total + 1e3 * s) for s in range(3)]
        for b in ("best_response", "no_control", "jotp"):
            groups[(sc, b)] = [_run(s, 100e3) for s in range(3)]
    schemes = ["swarmcontrol", "best_response", "no_control", "jotp"]
    verdicts = verdict.claim_verdicts(["s5", "s6"], schemes, groups, {})
    assert [v.claim.split(":")[0] for v in verdicts] == ["s5", "s6", "abstract"]
    mean = verdicts[2]
    # gains 91 % and 231 %: mean 161 % >= half of 159 %
    assert mean.outcome == REPRODUCED and "its mean gain over the second best" in mean.reason
    assert "s6: jotp (SC − s6: jotp = 231.0" in mean.reason


def test_seed_needs_on_hand_built_runs():
    # SC − BR on the sum: 10, 20, 30 kbit/s (SD 10 kbit/s); the reference's sum 100 kbit/s -> margin 10 kbit/s
    groups = {("x", "swarmcontrol"): [_run(s, 110e3 + 10e3 * s) for s in range(3)],
              ("x", "best_response"): [_run(0, 100e3), _run(1, 100e3), _run(2, 100e3, starved=True)]}
    refs = {f"x/{s}": {"utility": 2 * math.log(60), "min_session_bps": 60e3, "sum_bps": 100e3} for s in range(3)}
    needs = verdict.seed_needs(["x"], ["swarmcontrol", "best_response"], groups, refs)
    by = {n.metric.key: n for n in needs}
    assert by["sum"].paired.sd == pytest.approx(10e3)
    assert by["sum"].margin == pytest.approx(10e3)
    assert by["sum"].seeds == 4  # (1.96 · 10 / 10)^2 = 3.84 -> 4
    assert by["log_rate"].margin == pytest.approx(2 * math.log(1.1))
    assert by["log_rate"].starved == {"swarmcontrol": 0, "best_response": 1}
    rows = verdict.seed_need_rows(needs)
    assert rows[1][:3] == ["x", ranking.SUM.label, "best_response"] and rows[1][5:7] == ["10.0 kbit/s", "4"]
    assert rows[0][7] == "best_response starves a session on 1 of 3"
    header, top = verdict.max_rows(needs, ["swarmcontrol", "best_response"])
    assert header == ["metric", "vs best_response", "any scheme"]
    assert top[1] == [ranking.SUM.label, "4 (x)", "4 (x, vs best_response)"]
