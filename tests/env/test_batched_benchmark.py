"""The batched benchmark prints one row per (world, batch), ours beside VMAS's when VMAS is there."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_env.batched.benchmark import batched_table, periods_for, time_batched_env, vmas_available


def test_one_timing_is_positive_and_consistent():
    got = time_batched_env("toy_fdm", 3, periods=2)
    assert got["step_ms"] > 0
    assert abs(got["env_steps_per_s"] * got["step_ms"] / 1e3 - 3) < 1e-6
    assert abs(got["agent_steps_per_s"] / got["env_steps_per_s"] - 5) < 1e-9  # toy has 5 nodes


def test_the_table_has_a_row_per_world_and_batch():
    lines = batched_table([1, 2], periods=1, include_targets=False, sizes=(("toy_fdm", 8), ("s3", 8)))
    rows = [line for line in lines if line.startswith(("toy_fdm", "s3 "))]
    assert len(rows) == 4
    if vmas_available():
        assert all("x" in row.split("|")[-1] for row in rows)
    else:
        assert any("VMAS not installed" in line for line in lines)
    assert lines[-1].startswith("GPU:")


def test_big_batches_time_fewer_periods():
    assert periods_for(1, 8, 10) == 10
    assert periods_for(4096, 32, 10) == 2


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("args", "named"), [
    (["--batched", "--doc", str(ROOT / "missing.md")], "cannot read it"),
    (["--batched", "--doc", str(ROOT / "README.md")], "no generated block 'batched-benchmark'"),
    (["--doc", str(ROOT / "docs" / "batched.md")], "--doc goes with --batched"),
])
def test_a_bad_doc_is_refused_before_any_timing(args, named, capsys, monkeypatch):
    """A wrong --doc is named at once, not after a minute of timing (the table is never computed)."""
    import swarm_env.batched.benchmark as bench
    from swarm_env.benchmark import main

    monkeypatch.setattr(bench, "batched_table", lambda *a, **k: pytest.fail("timed before checking --doc"))
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert named in capsys.readouterr().err
