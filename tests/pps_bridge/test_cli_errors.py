"""Bad input to the node, emulator and demo command lines: exit 2 and one line on stderr naming the
flag and what it may be, before anything starts (no traceback)."""

from __future__ import annotations

import socket

import pytest

from pps_bridge.cli import demo_main, emulate_main, node_main
from pps_bridge.swarm import KEY_ENV

NODE = ["--agent", "R1", "--connection", "none", "--controller", "best_response"]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_node_missing_key_file(capsys, tmp_path):
    missing = tmp_path / "no-such.key"
    assert node_main([*NODE, "--swarm-key-file", str(missing)]) == 2
    line = _one_line(capsys)
    assert f"--swarm-key-file: got '{missing}'" in line and "allowed: a readable file" in line


def test_node_peers_count_must_match_the_scenario(monkeypatch, capsys):
    monkeypatch.setenv(KEY_ENV, "ab" * 32)
    assert node_main([*NODE, "--peers", "127.0.0.1:9001,127.0.0.1:9002,127.0.0.1:9003"]) == 2
    line = _one_line(capsys)
    assert "peers: got '3 nodes'; allowed: 8, one per node of scenario 's5'" in line


def test_node_port_in_use_names_the_flag(monkeypatch, capsys):
    monkeypatch.setenv(KEY_ENV, "ab" * 32)
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        args = ["--agent", "R1", "--controller", "best_response", "--connection", f"udpin:127.0.0.1:{port}"]
        assert node_main(args) == 2
        line = _one_line(capsys)
        assert f"connection: got 'udpin:127.0.0.1:{port}'" in line and "in use" in line
        assert node_main([*NODE, "--peer-base-port", str(port - 2)]) == 2  # R1 is index 2: its peer port
        line = _one_line(capsys)
        assert f"peers: got '127.0.0.1:{port}'" in line and "in use" in line
    finally:
        taken.close()


def test_node_peer_base_port_out_of_range(monkeypatch, capsys):
    monkeypatch.setenv(KEY_ENV, "ab" * 32)
    assert node_main([*NODE, "--peer-base-port", "70000"]) == 2
    assert "--peer-base-port: got 70000; allowed: an integer in [1, 65535]" in _one_line(capsys)


@pytest.mark.parametrize(("argv", "want"), [
    (["--index", "-1"], "--index: got -1; allowed: an integer in [0, 254]"),
    (["--index", "255"], "--index: got 255; allowed: an integer in [0, 254]"),
    (["--base-port", "70000"], "--base-port: got 70000; allowed: an integer in [1, 65535]"),
    (["--base-port", "65535", "--count", "2"], "--base-port: got 65535; allowed: an integer in [1, 65534]"),
    (["--count", "0"], "--count: got 0; allowed: an integer >= 1"),
])
def test_emulate_bad_flags(argv, want, capsys):
    assert emulate_main(argv) == 2
    assert want in _one_line(capsys)


@pytest.mark.parametrize(("argv", "want"), [
    (["--scenario", "nope"], "--scenario: got 'nope'; allowed: s1, s1_fdm, s2, s2_fdm, s3"),
    (["--periods", "0"], "--periods: got 0; allowed: an integer >= 1"),
    (["--speed", "0"], "--speed: got 0.0; allowed: a finite number > 0"),
    (["--speed", "-1"], "--speed: got -1.0; allowed: a finite number > 0"),
    (["--peer-loss", "1.5"], "--peer-loss: got 1.5; allowed: a fraction in [0, 1)"),
    (["--base-port", "70000"], "--base-port: got 70000; allowed: an integer in [1, 65327]"),
])
def test_demo_bad_flags_stop_before_anything_starts(argv, want, capsys):
    assert demo_main(argv) == 2
    line = _one_line(capsys)
    assert line.startswith("swarmcontrol-demo: ") and want in line
