"""Tiny sweeps through the command produce the report folder: REPORT.md, tables, manifest, PNGs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from experiments import cli

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _pngs_ok(out, names):
    for name in names:
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, name


def test_compare_end_to_end(tmp_path):
    out = tmp_path / "cmp"
    rc = cli.main(["compare", "--scenarios", "s3", "--controllers", "swarmcontrol", "best_response", "--seeds", "1",
                   "--periods", "6", "--window", "3", "--workers", "1", "--no-progress", "--out", str(out)])
    assert rc == cli.EXIT_OK
    report = (out / "REPORT.md").read_text()
    assert "| s3 |" in report and "swarmcontrol" in report and "208 %" in report  # the paper's s3 gain beside ours
    _pngs_ok(out, ["compare_throughput.png", "compare_throughput_time.png"])
    runs = _rows(out / "runs.csv")
    steps = _rows(out / "steps.csv")
    assert sorted(r["controller"] for r in runs) == ["best_response", "swarmcontrol"]
    assert len(steps) == 2 * 6
    for run in runs:  # the summary metric is the mean of the last 3 per-step network throughputs
        mine = [float(s["network_throughput_bps"]) for s in steps if s["key"] == run["key"]]
        assert float(run["throughput_bps"]) == pytest.approx(np.mean(mine[-3:]))
    sizes = {r["controller"]: int(r["message_size"]) for r in runs}
    assert sizes["swarmcontrol"] > sizes["best_response"] == 8  # sized per scheme (see test_experiments_episode)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["package_version"] and manifest["git_revision"]
    assert {r["controller"] for r in manifest["runs"]} == {"swarmcontrol", "best_response"}
    assert all("params" in r and r["params"]["periods"] == 6 for r in manifest["runs"])


def test_switch_relay_flight_scale_end_to_end(tmp_path):
    common = ["--no-progress", "--workers", "1"]
    assert cli.main(["switch", "--periods", "8", *common, "--out", str(tmp_path / "sw")]) == cli.EXIT_OK
    report = (tmp_path / "sw" / "REPORT.md").read_text()
    assert "Live objective switch" in report and "(8 nodes)" in report
    _pngs_ok(tmp_path / "sw", ["switch_s1_swarmcontrol_session_stop.png", "switch_s1_swarmcontrol_live.png"])
    runs = _rows(tmp_path / "sw" / "runs.csv")
    assert sorted(r["objective"] for r in runs) == ["max_log_rate", "max_log_rate", "min_power"]

    assert cli.main(["relay", "--periods", "4", "--seeds", "1", *common, "--out", str(tmp_path / "rl")]) == 0
    report = (tmp_path / "rl" / "REPORT.md").read_text()
    assert "| E |" in report and "> 20" in report
    _pngs_ok(tmp_path / "rl", ["relay_s4_swarmcontrol_nodes.png"])

    assert cli.main(["flight", "--periods", "4", "--seeds", "1", "--scenarios", "s5", "--controllers",
                     "best_response", *common, "--out", str(tmp_path / "fl")]) == 0
    _pngs_ok(tmp_path / "fl", ["flight_throughput.png", "flight_s5_trajectories.png"])

    assert cli.main(["scale", "--sizes", "8", "12", "--periods", "2", "--controllers", "no_control",
                     "best_response", *common, "--out", str(tmp_path / "sc")]) == 0
    runs = _rows(tmp_path / "sc" / "runs.csv")
    assert sorted((int(r["num_nodes"]), r["controller"]) for r in runs) == [
        (8, "best_response"), (8, "no_control"), (12, "best_response"), (12, "no_control")]
    assert all(float(r["act_s_per_step"]) > 0 for r in runs)
    _pngs_ok(tmp_path / "sc", ["scale.png"])


def test_compare_on_an_fdm_scenario_writes_the_report_that_decides(tmp_path, monkeypatch):
    out = tmp_path / "fdm"
    # hold mode (no motion layer): the reference searches only holding configurations, which keeps this fast
    argv = ["compare", "--scenarios", "toy_fdm", "--controllers", "swarmcontrol", "best_response", "--seeds", "2",
            "--periods", "4", "--window", "2", "--layers", "physical", "network", "transport", "mac",
            "--workers", "1", "--no-progress", "--out", str(out)]
    assert cli.main(argv) == cli.EXIT_OK
    report = (out / "REPORT.md").read_text()
    for heading in ("## Verdicts on the paper's claims", "## Ranking per scenario", "### toy_fdm",
                    "## Seeds needed for a paired comparison with SwarmControl",
                    "## Calibration of the FDM scenarios (from gains alone)"):
        assert heading in report, heading
    assert "toy_fdm (it stands for none of the paper's scenarios)" in report  # no claim to judge on the toy
    assert "Rule (`experiments.verdict`)" in report
    ranked = [line for line in report.splitlines()
              if line.startswith("| Σ ln(r/1 kbit/s) |") and line.split("|")[2].strip().isdigit()]
    assert {line.split("|")[3].strip() for line in ranked} == {"swarmcontrol", "best_response"}
    assert "| toy_fdm | `multi_hop` | holds |" in report and "2 of 2" in report
    assert "| toy_fdm | sum throughput (kbit/s) | best_response |" in report  # a seeds-needed row
    _pngs_ok(out, ["compare_log_rate.png"])
    assert "`compare_log_rate.png`" in report and "holding every node where it starts" in report
    cached = {name: (out / name).read_text() for name in ("references.json", "calibration.json")}

    # --resume: the references and the calibration come from the folder, not from a new search
    from decomposition.reference import true_world
    from swarm_env.scenarios import calibration

    def boom(*args, **kwargs):
        raise AssertionError("recomputed on --resume")

    monkeypatch.setattr(true_world, "true_world_reference", boom)
    monkeypatch.setattr(calibration, "calibrate", boom)
    assert cli.main([*argv, "--resume"]) == cli.EXIT_OK
    assert (out / "REPORT.md").read_text().count("### toy_fdm") == 1
    assert {name: (out / name).read_text() for name in cached} == cached
