"""The relay-start stability study (experiments.stability): moved starts, the summary, the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.stability import main, moved_scenario, summarize
from swarm_env import scenarios


def test_every_free_relay_moves_by_the_offset_and_nothing_else_moves():
    sc = scenarios.get("s6_fdm")
    moved = moved_scenario(sc, 0.02, draw=3, seed=0)
    for before, after in zip(sc.nodes, moved.nodes, strict=True):
        shift = float(np.linalg.norm(np.subtract(after.position_m, before.position_m)))
        assert shift == pytest.approx(0.02 if before.movable else 0.0, abs=1e-12)
    assert moved_scenario(sc, 0.02, draw=0, seed=0) is sc
    again = moved_scenario(sc, 0.02, draw=3, seed=0)
    assert [n.position_m for n in again.nodes] == [n.position_m for n in moved.nodes]
    other = moved_scenario(sc, 0.02, draw=4, seed=0)
    assert [n.position_m for n in other.nodes] != [n.position_m for n in moved.nodes]


def test_the_summary_takes_the_largest_relative_change_from_the_unmoved_run():
    records = [{"scenario": "a", "draw": d, "throughput_bps": t} for d, t in ((0, 200.0), (1, 210.0), (2, 188.0))]
    row = summarize(records, tolerance=0.05)["a"]
    assert row["changes"] == pytest.approx([0.05, 0.06])
    assert row["max_change"] == pytest.approx(0.06) and row["holds"] is False
    assert summarize(records, tolerance=0.07)["a"]["holds"] is True


@pytest.mark.slow
def test_swarmcontrols_end_throughput_on_s5_fdm_moves_at_most_5_percent_for_2_cm(tmp_path, capsys):
    assert main(["--scenarios", "s5_fdm", "--draws", "3", "--out", str(tmp_path), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "stability.json").read_text())["summary"]["s5_fdm"]
    assert summary["unmoved_bps"] > 100_000.0
    assert summary["max_change"] <= 0.05
