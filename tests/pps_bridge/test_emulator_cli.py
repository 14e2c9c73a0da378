"""``swarmcontrol-emulate`` refuses bad flags with one line naming the flag and what it allows (exit 2)."""

from __future__ import annotations

import socket

import pytest

from pps_bridge.cli import emulate_main


@pytest.mark.parametrize("argv, flag, allowed", [
    (["--base-port", "70000"], "--base-port: got 70000", "[1, 65535]"),
    (["--base-port", "65535", "--index", "3"], "--base-port: got 65535", "[1, 65532]"),
    (["--index", "-1"], "--index: got -1", "[0, 254]"),
    (["--index", "255"], "--index: got 255", "[0, 254]"),
    (["--speed", "0"], "--speed: got 0.0", "a finite number > 0"),
    (["--speed", "-1"], "--speed: got -1.0", "a finite number > 0"),
    (["--speed", "nan"], "--speed: got nan", "a finite number > 0"),
    (["--physics-hz", "0"], "--physics-hz: got 0.0", "> 0"),
    (["--count", "0"], "--count: got 0", ">= 1"),
    (["--host", "no.such.host.invalid"], "--host: got 'no.such.host.invalid'", "IPv4"),
    (["--local-port", "70000"], "--local-port: got 70000", "[1, 65535]"),
])
def test_bad_flags_exit_2_with_one_line_naming_the_flag(capsys, argv, flag, allowed):
    assert emulate_main([*argv, "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"swarmcontrol-emulate: {flag}") and allowed in err


def test_a_local_port_in_use_is_named(capsys):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        port = taken.getsockname()[1]
        assert emulate_main(["--local-port", str(port), "--duration", "0.1"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert err.startswith(f"swarmcontrol-emulate: --local-port: {port} cannot be bound") and "free UDP port" in err
    finally:
        taken.close()


def test_a_free_local_port_is_served(capsys):
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    assert emulate_main(["--local-port", str(port), "--duration", "0.3"]) == 0
