"""pybullet is imported without its "pybullet build time" console line (it interleaved with progress bars)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_importing_the_pybullet_modules_prints_nothing():
    out = _run("import swarm_env.flight.pybullet_backend, swarm_env.radio.obstacles, pybullet; print('after')")
    assert out.returncode == 0, out.stderr
    assert out.stdout == "after\n" and "build time" not in out.stderr


def test_plain_pybullet_does_print_the_line_the_helper_hides():
    # guards the test above: if pybullet stopped printing, it would pass for the wrong reason
    out = _run("import pybullet")
    assert "pybullet build time" in out.stdout + out.stderr


def test_the_descriptors_are_restored_after_the_silenced_block():
    out = _run("import os\nfrom swarm_env.pybullet_import import silenced_fds\n"
               "with silenced_fds(1, 2):\n    os.write(1, b'hidden'); os.write(2, b'hidden')\n"
               "os.write(1, b'shown-out'); os.write(2, b'shown-err')")
    assert out.returncode == 0
    assert out.stdout == "shown-out" and out.stderr == "shown-err"
