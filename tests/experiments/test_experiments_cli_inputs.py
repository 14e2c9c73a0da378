"""The command's first contact: --help loads nothing heavy, bad values stop before any run, and a
sweep in which every run failed writes no report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import cli
from experiments.studies import STUDIES, TITLES

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("cvxpy", "pybullet", "torch", "matplotlib", "numpy", "scipy", "controllers", "swarm_env",
         "experiments.engines")

# run the command in a fresh interpreter (this one has imported everything) and list what it loaded
_PROBE = """
import json, runpy, sys
sys.argv = ["swarmcontrol", *json.loads(sys.argv[1])]
try:
    {entry}
except SystemExit as exc:
    code = exc.code
print(json.dumps({{"code": code, "loaded": sorted(m for m in {heavy!r} if m in sys.modules)}}))
"""


def _probe(argv: list[str], entry: str) -> dict:
    code = _PROBE.format(entry=entry, heavy=HEAVY)
    done = subprocess.run([sys.executable, "-c", code, json.dumps(argv)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("entry", [
    'runpy.run_module("experiments", run_name="__main__")',  # python -m experiments
    "from experiments.cli import main; sys.exit(main())",  # the swarmcontrol console script
])
@pytest.mark.parametrize("argv", [["--help"], ["-h"]])
def test_help_imports_nothing_heavy(entry, argv):
    result = _probe(argv, entry)
    assert result == {"code": 0, "loaded": []}


@pytest.mark.parametrize(("argv", "code"), [
    *(([name, "--help"], 0) for name in (*TITLES, "train")),
    (["compare", "--seeds", "three"], 2),  # a bad flag is refused as fast
])
def test_a_subcommand_help_imports_nothing_heavy(argv, code):
    """The options live in experiments.studies.options; the study modules (plots, report, spec: cvxpy,
    matplotlib, numpy, scipy) are imported only by the command that runs a study (~2.5 s -> ~0.1 s)."""
    result = _probe(argv, "from experiments.cli import main; sys.exit(main())")
    assert result == {"code": code, "loaded": []}


def test_study_titles_options_and_restated_constants_match_their_modules():
    from experiments import engines, spec
    from experiments.studies import options
    from swarm_env.environment import config

    assert list(STUDIES) == list(TITLES) == list(options.DEFAULTS) == list(options.ADD_ARGUMENTS)
    for name, title in TITLES.items():
        study = STUDIES[name]
        assert title == study.TITLE and name == study.NAME
        assert options.DESCRIPTIONS[name] == study.__doc__.strip().splitlines()[0]
        assert study.DEFAULTS is options.DEFAULTS[name] and study.add_arguments is options.ADD_ARGUMENTS[name]
    assert (options.PHYSICS, options.ENGINES) == (config.PHYSICS, engines.ENGINES)
    assert options.DEFAULT_MIN_SINR_DB == spec.DEFAULT_MIN_SINR_DB
    assert options.default_workers() == engines.default_workers()


def _usage_error(capsys, argv: list[str], tmp_path) -> str:
    rc = cli.main([*argv, "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_USAGE
    assert not (tmp_path / "out").exists()  # stopped before writing anything
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(("argv", "expected"), [
    (["compare", "--first-seed", "-5"], "--first-seed: got -5; allowed: an integer >= 0"),
    (["relay", "--first-seed", "-1"], "--first-seed: got -1; allowed: an integer >= 0"),
    (["compare", "--min-sinr-db", "nan"], "--min-sinr-db: got nan; allowed: a finite number of dB"),
    (["switch", "--stop-session", "2"], "--stop-session: got 2; allowed: a session index in [0, 1]"),
    (["switch", "--stop-session", "-1"], "--stop-session: got -1; allowed: a session index in [0, 1]"),
    (["scale", "--max-seconds", "nan"], "--max-seconds: got nan; allowed: a number of seconds > 0"),
    (["compare", "--workers", "0"], "--workers: got 0; allowed: an integer >= 1"),
    (["compare", "--scenarios", "my.yaml"], "--scenarios: got 'my.yaml'; allowed: "),
])
def test_bad_values_fail_before_any_run(capsys, tmp_path, argv, expected):
    line = _usage_error(capsys, argv, tmp_path)
    assert line.startswith(f"swarmcontrol {argv[0]}: error: ") and expected in line


def test_out_that_is_a_file(capsys, tmp_path):
    target = tmp_path / "taken"
    target.write_text("not a folder")
    assert cli.main(["compare", "--out", str(target), "--no-progress"]) == cli.EXIT_USAGE
    assert "--out: got" in capsys.readouterr().err and target.read_text() == "not a folder"


def test_no_report_when_every_run_failed(tmp_path, monkeypatch, capsys):
    def fail(spec):
        raise RuntimeError(f"simulated failure of {spec.controller}")

    monkeypatch.setattr(cli, "execute", fail)
    out = tmp_path / "out"
    rc = cli.main(["compare", "--scenarios", "toy", "--controllers", "no_control", "best_response", "--seeds", "1",
                   "--periods", "2", "--workers", "1", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_RUNS_FAILED
    assert not (out / "REPORT.md").exists() and not (out / "runs.csv").exists() and not list(out.glob("*.png"))
    assert "2 failed" in err and "no report was written" in err and "RuntimeError: simulated failure" in err


def test_a_report_is_still_written_when_some_runs_finished(tmp_path, monkeypatch, capsys):
    from experiments.episode import execute

    def half(spec):
        if spec.controller == "best_response":
            raise RuntimeError("simulated failure")
        return execute(spec)

    monkeypatch.setattr(cli, "execute", half)
    out = tmp_path / "out"
    rc = cli.main(["compare", "--scenarios", "toy", "--controllers", "no_control", "best_response", "--seeds", "1",
                   "--periods", "2", "--window", "1", "--workers", "1", "--no-progress", "--out", str(out)])
    assert rc == cli.EXIT_RUNS_FAILED and (out / "REPORT.md").exists()
    assert "1 failed" in capsys.readouterr().err
