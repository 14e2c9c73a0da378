"""The medium's JSON files (results, node status) follow the user's umask like open(), not mkstemp's 0600."""

from __future__ import annotations

import json
import os
import stat

import pytest

from pps_bridge.medium import write_json_atomic


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600)])
def test_write_json_atomic_follows_the_umask_and_leaves_no_temporary_file(tmp_path, mask, expected):
    saved = os.umask(mask)
    try:
        path = tmp_path / "results.json"
        write_json_atomic(str(path), {"periods": [1, 2]})
        write_json_atomic(str(path), {"periods": [1, 2, 3], "done": True})  # replaced whole
    finally:
        os.umask(saved)
    assert stat.S_IMODE(os.stat(path).st_mode) == expected
    assert json.loads(path.read_text()) == {"periods": [1, 2, 3], "done": True}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "status.json"
    write_json_atomic(str(path), {"ok": 1})
    with pytest.raises(TypeError):
        write_json_atomic(str(path), {"bad": object()})  # not JSON-serializable, fails mid-write
    assert json.loads(path.read_text()) == {"ok": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["status.json"]
