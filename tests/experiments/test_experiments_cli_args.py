"""Bad arguments fail fast (before any run) with the option's name and the list of valid values."""

from __future__ import annotations

import sys
import types

import pytest

import controllers
import swarm_env
from experiments import cli
from swarm_env.environment.config import OBJECTIVES


def _fail(capsys, argv: list[str], tmp_path) -> str:
    rc = cli.main([*argv, "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_USAGE
    assert not (tmp_path / "out").exists()  # failed before writing anything
    return err


def test_unknown_scenario_lists_scenarios(capsys, tmp_path):
    err = _fail(capsys, ["compare", "--scenarios", "s1", "nowhere"], tmp_path)
    assert "--scenarios" in err and "'nowhere'" in err
    for name in swarm_env.scenarios.names():
        assert name in err


def test_unknown_controller_lists_controllers(capsys, tmp_path):
    err = _fail(capsys, ["compare", "--controllers", "magic"], tmp_path)
    assert "--controllers" in err and "'magic'" in err
    for name in controllers.policy_names():
        assert name in err


@pytest.mark.parametrize("command", ["compare", "flight"])
def test_unknown_objective_lists_objectives(capsys, tmp_path, command):
    err = _fail(capsys, [command, "--objective", "max_fun"], tmp_path)
    assert "--objective" in err and "'max_fun'" in err
    for name in OBJECTIVES:
        assert name in err


def test_unknown_objective_in_switch(capsys, tmp_path):
    err = _fail(capsys, ["switch", "--objectives", "max_log_rate", "nap"], tmp_path)
    assert "--objectives" in err and "'nap'" in err and "min_power" in err


@pytest.mark.parametrize("command", ["compare", "relay", "scale"])
def test_zero_seeds(capsys, tmp_path, command):
    err = _fail(capsys, [command, "--seeds", "0"], tmp_path)
    assert "--seeds: got 0" in err and ">= 1" in err


def test_other_bad_values(capsys, tmp_path):
    assert "--periods" in _fail(capsys, ["compare", "--periods", "0"], tmp_path)
    assert "--physics" in _fail(capsys, ["compare", "--physics", "warp"], tmp_path)
    assert "motion, mac, physical, network, transport" in _fail(capsys, ["compare", "--layers", "warp"], tmp_path)
    assert "--sizes" in _fail(capsys, ["scale", "--sizes", "4"], tmp_path)
    assert "jotp" in _fail(capsys, ["compare", "--objective", "min_power"], tmp_path)
    assert "--stop-s" in _fail(capsys, ["switch", "--periods", "10", "--stop-s", "50"], tmp_path)
    assert "--engine" in _fail(capsys, ["compare", "--scenarios", "toy", "--controllers", "no_control",
                                        "--seeds", "1", "--periods", "1", "--engine", "slurm"], tmp_path)


def test_rl_needs_an_existing_model(capsys, tmp_path):
    err = _fail(capsys, ["compare", "--controllers", "rl", "--model", str(tmp_path / "missing.zip")], tmp_path)
    assert ("--model" in err and "missing.zip" in err) if "rl" in controllers.policy_names() else "--controllers" in err


def test_list_shows_everything(capsys):
    assert cli.main(["list"]) == cli.EXIT_OK
    out = capsys.readouterr().out
    for name in (*swarm_env.scenarios.names(), *controllers.policy_names(), *OBJECTIVES, "compare", "scale"):
        assert name in out


def test_train_forwards_its_arguments(monkeypatch):
    seen = {}

    def fake_main(argv):
        seen["argv"] = argv
        return 7

    monkeypatch.setitem(sys.modules, "experiments.train", types.SimpleNamespace(main=fake_main))
    assert cli.main(["train", "--scenario", "s1", "--steps", "5"]) == 7
    assert seen["argv"] == ["--scenario", "s1", "--steps", "5"]


def test_train_without_the_rl_extra_says_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "experiments.train", None)  # import raises ImportError
    assert cli.main(["train", "--help"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "rl" in err and "pip install" in err


def _specs(argv: list[str]):
    args = cli._parser().parse_args(argv)
    return cli.STUDIES[args.command].build_specs(args)


def test_defaults_and_full_protocol():
    sweep, specs = _specs(["compare"])
    assert len(specs) == 6 * 4 * 3 and {s.periods for s in specs} == {60} and {s.window for s in specs} == {20}
    assert {s.physics for s in specs} == {"kinematic"}
    sweep, specs = _specs(["compare", "--full"])
    assert len(specs) == 6 * 4 * 10 and {s.periods for s in specs} == {180} and sweep.seeds == tuple(range(10))
    _, specs = _specs(["switch", "--full"])
    assert {s.stop_s for s in specs if s.stop_s is not None} == {180.0} and {s.periods for s in specs} == {360}
    _, specs = _specs(["relay", "--full"])
    assert len(specs) == 2 * 10 and {s.periods for s in specs} == {240}  # 10 × 4-min runs per objective
    _, specs = _specs(["flight", "--full"])
    assert len(specs) == 2 * 4 * 10 and {s.periods for s in specs} == {120}  # 10 × 2-min flights
    _, specs = _specs(["scale"])
    assert sorted({s.scenario for s in specs}) == sorted(f"swarm{n}" for n in (8, 16, 32, 64, 128, 256, 500))
