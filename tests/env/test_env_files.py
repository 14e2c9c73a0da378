"""Files are written atomically with the user's umask (as a plain open() would), not 0600."""

from __future__ import annotations

import os
import stat

import pytest

from experiments.store import ResultStore
from swarm_env import scenarios
from swarm_env.files import atomic_path, atomic_write_bytes, atomic_write_text


@pytest.fixture
def umask():
    """Set the process umask for one test and restore it afterwards."""
    saved = os.umask(0o022)
    os.umask(saved)

    def set_mask(mask: int) -> None:
        os.umask(mask)

    yield set_mask
    os.umask(saved)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_follow_the_umask_like_open(tmp_path, umask, mask, expected):
    umask(mask)
    with open(tmp_path / "plain.txt", "w") as handle:
        handle.write("x")
    assert _mode(tmp_path / "plain.txt") == expected  # the reference: what open() gives
    assert _mode(atomic_write_text(tmp_path / "a.txt", "hello")) == expected
    assert _mode(atomic_write_bytes(tmp_path / "sub" / "b.bin", b"\x00\x01")) == expected
    assert (tmp_path / "a.txt").read_text() == "hello" and (tmp_path / "sub" / "b.bin").read_bytes() == b"\x00\x01"


def test_an_existing_file_keeps_its_mode_and_a_failed_write_leaves_it_alone(tmp_path, umask):
    umask(0o022)
    path = tmp_path / "kept.txt"
    atomic_write_text(path, "old")
    os.chmod(path, 0o640)
    atomic_write_text(path, "new")
    assert _mode(path) == 0o640 and path.read_text() == "new"
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer failed")
    assert path.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.txt"]  # no temporary file left behind


def test_result_files_and_scenarios_are_0644_under_umask_022(tmp_path, umask):
    umask(0o022)
    scenario = scenarios.get("toy")
    scenario.save(tmp_path / "toy.yaml")
    scenario.save(tmp_path / "toy.json")
    store = ResultStore(tmp_path / "out")
    record = {"summary": {"key": "k1", "study": "s", "scenario": "toy", "controller": "c", "label": "c", "seed": 0},
              "steps": [{"time_s": 1.0}]}
    written = [store.save_run(record), *store.write_tables([record])]
    for path in [tmp_path / "toy.yaml", tmp_path / "toy.json", *written]:
        assert _mode(path) == 0o644, path
