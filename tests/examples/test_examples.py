"""Every script in examples/ runs as a user would run it (a subprocess, a few periods) and prints
what its docstring promises."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, tmp_path: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's packages, wherever it is installed
    out = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "pybullet build time" not in out.stdout + out.stderr
    return out.stdout


def test_every_example_has_a_test():
    tested = set(re.findall(r'run_example\("(\w+\.py)"', Path(__file__).read_text()))
    assert tested == {p.name for p in EXAMPLES.glob("*.py")}


def test_one_episode(tmp_path):
    text = run_example("one_episode.py", "--periods", "4", tmp_path=tmp_path)
    assert len(re.findall(r"^period +\d+: +[\d.]+ kbit/s$", text, re.M)) == 4
    assert re.search(r"swarmcontrol on s3: [\d.]+ kbit/s over the last 4 periods", text)


def test_compare_controllers(tmp_path):
    text = run_example("compare_controllers.py", "--scenario", "s3", "--periods", "3", "no_control",
                       "best_response", tmp_path=tmp_path)
    rows = {line.split()[0]: float(line.split()[1]) for line in text.splitlines()
            if line.split()[:1] in (["no_control"], ["best_response"])}
    assert set(rows) == {"no_control", "best_response"} and all(v >= 0 for v in rows.values())
    assert re.search(r"^best: (no_control|best_response)$", text, re.M)


def test_custom_scenario(tmp_path):
    text = run_example("custom_scenario.py", "--periods", "3", tmp_path=tmp_path)
    assert text.startswith("rooftop: 5 nodes, 2 sessions")
    assert re.search(r"^video1: [\d.]+ kbit/s at the end$", text, re.M)
    assert len(re.findall(r" at \( *[\d.]+, +[\d.]+, +[\d.]+\) m$", text, re.M)) == 5
    assert not list(tmp_path.iterdir())  # the YAML lived in a temporary folder


def test_directive_to_programs(tmp_path):
    text = run_example("directive_to_programs.py", "--node", "C", tmp_path=tmp_path)
    assert "directive problems: none" in text and "=== node C's instance ===" in text
    assert "MSG.lambda" in text and "opt_var" in text
    assert re.search(r"centralized reference .*: optimal, total power [\d.]+ mW", text)


@pytest.mark.parametrize("periods", ["3"])
def test_flat_rl_wrapper(tmp_path, periods):
    text = run_example("flat_rl_wrapper.py", "--periods", periods, tmp_path=tmp_path)
    assert re.search(r"^8 agents; observation Box\(-1\.0, 1\.0, \(\d+,\), float32\)", text)
    assert f"random flat actions for {periods} periods" in text


@pytest.mark.parametrize(("name", "args", "line"), [
    ("one_episode.py", ["--periods", "0"], "argument --periods: got '0'; allowed: an integer >= 1"),
    ("one_episode.py", ["--controller", "bogus"], "argument --controller: invalid choice: 'bogus'"),
    ("compare_controllers.py", ["--seed", "-1"], "argument --seed: got '-1'; allowed: an integer >= 0"),
    ("custom_scenario.py", ["--periods", "-1"], "argument --periods: got '-1'; allowed: an integer >= 1"),
    ("flat_rl_wrapper.py", ["--periods", "0"], "argument --periods: got '0'; allowed: an integer >= 1"),
])
def test_bad_options_end_in_one_usage_line(capsys, monkeypatch, name, args, line):
    import runpy

    monkeypatch.setattr(sys, "argv", [name, *args])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1].startswith(f"{name}: error: {line}")


def test_batched_worlds(tmp_path):
    text = run_example("batched_worlds.py", "--scenario", "toy_fdm", "--worlds", "8", "--periods", "3",
                       tmp_path=tmp_path)
    assert len(re.findall(r"^period +\d+: mean network throughput over 8 worlds +[\d.]+ kbit/s$", text, re.M)) == 3
    assert re.search(r"8 worlds of toy_fdm: \d+ env steps/s", text)
    diff = float(re.search(r"largest observation difference ([\d.e+-]+)", text).group(1))
    assert diff < 1e-5
