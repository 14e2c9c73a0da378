"""The report's calibration table: rendering a hand-built entry, and the cache on a tiny real scenario."""

from __future__ import annotations

import json

import pytest

from experiments import calibration_report
from swarm_env import scenarios
from swarm_env.scenarios import calibration


def test_rows_give_the_mean_geometry_its_detail_and_the_seeds_that_fail():
    entries = {"x_fdm": {
        "criteria": ["multi_hop", "power_control"], "shadowing": True,
        "mean": [{"name": "multi_hop", "holds": True, "detail": "S1 direct 2.0 dB"},
                 {"name": "power_control", "holds": False, "detail": "geometric-mean rate +5% (needs +20%)"}],
        "seeds": {"0": {"multi_hop": True, "power_control": True}, "1": {"multi_hop": True, "power_control": False},
                  "2": {"multi_hop": True, "power_control": False}, "7": {"multi_hop": False}}}}
    rows = calibration_report.calibration_rows(entries, [0, 1, 2])
    assert rows == [
        ["x_fdm", "`multi_hop`", "holds", "S1 direct 2.0 dB", "3 of 3"],
        ["x_fdm", "`power_control`", "**fails**", "geometric-mean rate +5% (needs +20%)",
         "1 of 3 (fails on seeds 1, 2)"],
    ]
    entries["x_fdm"]["shadowing"] = False
    rows = calibration_report.calibration_rows(entries, [0, 1])
    assert rows[0][4] == "2 of 2; no shadowing: every draw is the mean geometry"


def test_calibrations_of_a_real_scenario_are_cached_and_extended_seed_by_seed(tmp_path, monkeypatch):
    # s1_fdm (shadowed: each draw calibrated on its own) is in the FDM world; s1 (random access) is skipped
    entries = calibration_report.calibrations(["s1_fdm", "s1"], [0, 1], tmp_path)
    assert list(entries) == ["s1_fdm"]
    entry = entries["s1_fdm"]
    assert entry["criteria"] == list(calibration.CRITERIA["s1_fdm"]) and entry["shadowing"]
    assert all(c["holds"] for c in entry["mean"])  # the designed geometry meets its criteria (tested elsewhere too)
    assert set(entry["seeds"]) == {"0", "1"}
    assert entry["seeds"]["1"] == {c.name: c.holds for c in calibration.criteria_by_seed(
        scenarios.get("s1_fdm"), [1])[1]}
    cached = json.loads((tmp_path / calibration_report.CACHE_NAME).read_text())
    assert cached["s1_fdm"] == entry

    def boom(*args, **kwargs):
        raise AssertionError("calibrated again")

    asked = []

    def record(scenario, seeds):
        seeds = list(seeds)
        asked.append(seeds)
        return {s: [calibration.Criterion(n, True, "") for n in entry["criteria"]] for s in seeds}

    monkeypatch.setattr(calibration, "calibrate", boom)
    monkeypatch.setattr(calibration, "criteria_by_seed", record)
    assert calibration_report.calibrations(["s1_fdm"], [0, 1], tmp_path)["s1_fdm"] == entry  # from the cache
    assert asked == []
    calibration_report.calibrations(["s1_fdm"], [0, 1, 2], tmp_path)  # only the new seed is calibrated
    assert asked == [[2]]


def test_a_room_without_shadowing_is_calibrated_once(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("each draw is the mean geometry: nothing to calibrate per seed")

    monkeypatch.setattr(calibration, "criteria_by_seed", boom)
    entry = calibration_report.calibrations(["toy_fdm"], [0, 1, 2], tmp_path)["toy_fdm"]
    assert not entry["shadowing"]
    assert entry["seeds"] == {str(s): {c["name"]: c["holds"] for c in entry["mean"]} for s in range(3)}


def test_criteria_by_seed_calibrates_each_draw_or_once_without_shadowing(monkeypatch):
    drawn = []
    monkeypatch.setattr(calibration, "calibrate", lambda sc, seed: drawn.append(seed) or seed)
    monkeypatch.setattr(calibration, "check_criteria",
                        lambda seed: [calibration.Criterion("multi_hop", seed != 5, ""), calibration.Criterion(
                            "route_choice", True, "")])
    shadowed = scenarios.get("s1_fdm")
    assert shadowed.channel.shadowing_sigma_db > 0
    by_seed = calibration.criteria_by_seed(shadowed, [3, 5])
    assert drawn == [3, 5] and [c.holds for c in by_seed[5]] == [False, True]
    assert calibration.seed_counts(shadowed, [3, 5]) == {"multi_hop": 1, "route_choice": 2}
    assert calibration.seed_counts(shadowed, 2) == {"multi_hop": 2, "route_choice": 2}  # draws 0 and 1
    drawn.clear()
    plain = scenarios.get("toy_fdm")  # no shadowing: every draw is the mean geometry
    assert calibration.seed_counts(plain, [3, 5, 8]) == {"multi_hop": 3, "route_choice": 3}
    assert drawn == [None]


@pytest.mark.parametrize("name", ["toy_fdm", "s3_fdm"])
def test_criteria_names_are_the_stated_ones(name):
    assert calibration.criteria_names(scenarios.get(name)) == calibration.CRITERIA[name]
    assert calibration.criteria_names(scenarios.get("s1")) == ("multi_hop",)  # not listed: the default
