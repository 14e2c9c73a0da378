"""The comparison report's marks and intervals on constructed runs (no simulation)."""

from __future__ import annotations

import argparse
import math

from experiments.report import write_report
from experiments.stats import FAILED_MARK, NEVER_SETTLES_MARK
from experiments.studies import compare
from experiments.studies.common import Sweep


def _record(controller: str, seed: int, throughput_bps: float, settle_s: float) -> dict:
    summary = {"scenario": "s1", "controller": controller, "seed": seed, "throughput_bps": throughput_bps,
               "min_session_throughput_bps": throughput_bps / 2, "jain_fairness": 0.9, "tx_power_total_w": 0.01,
               "settle_s": settle_s, "act_s_per_step": 0.001, "policy_failures": 0}
    steps = [{"time_s": float(t), "network_throughput_bps": throughput_bps * t / 10} for t in range(1, 11)]
    return {"summary": summary, "steps": steps}


def test_a_failed_cell_and_a_never_settling_run_get_their_own_marks(tmp_path):
    sweep = Sweep(scenarios=("s1",), controllers=("swarmcontrol", "best_response", "no_control"), seeds=(0, 1, 2),
                  periods=10, window=3, physics="kinematic", model=None)
    records = [_record("swarmcontrol", s, 100e3 + 10e3 * s, 4.0) for s in range(3)]
    records += [_record("best_response", s, 50e3, math.nan if s == 0 else 6.0) for s in range(3)]
    # no_control: every run failed (no records)
    body, files = compare.report(records, sweep, argparse.Namespace(), tmp_path)
    table = next(line for line in body.splitlines() if line.startswith("| s1 |"))
    assert table.split("|")[2:5] == [" 110.0 [100.0, 120.0] ", " 50.0 [50.0, 50.0] ", f" {FAILED_MARK} "]
    details = {line.split("|")[2].strip(): line for line in body.splitlines() if line.startswith("| s1 | ")
               and line.count("|") > 8}
    assert "6.0 [6.0, 6.0] (1 of 3 never settles)" in details["best_response"]
    assert details["no_control"].count(FAILED_MARK) == 5 and NEVER_SETTLES_MARK not in details["no_control"]
    assert all(p.exists() for p in files)
    report = write_report(tmp_path, "t", ["swarmcontrol"], compare.protocol(sweep, argparse.Namespace(
        objective="max_log_rate")), body, files, {}, "3 runs").read_text()
    assert "percentile bootstrap" in report
    assert f"`{FAILED_MARK}`: no run of the cell finished" in report and f"`{NEVER_SETTLES_MARK}`:" in report


def test_a_legend_outside_covers_no_axes():
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from experiments.plots import legend_beside, legend_outside

    fig = Figure(figsize=(8, 3), layout="constrained")
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for ax in (left, right):
        for k in range(4):
            ax.plot(np.arange(10), np.arange(10) * k, label=f"scheme {k}")
    legend_outside(fig)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert len(fig.legends[0].get_texts()) == 4  # one entry per label over both panels
    assert not any(box.overlaps(ax.get_window_extent()) for ax in (left, right))
    legend_beside(left, [left, right])
    canvas.draw()
    assert not left.get_legend().get_window_extent().overlaps(left.get_window_extent())
