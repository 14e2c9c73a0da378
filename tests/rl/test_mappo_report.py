"""The MAPPO report's table (paired against SwarmControl on the same seeds) and its learning-curve plot."""

from __future__ import annotations

import json

import pytest

from experiments.rl.mappo_report import main, plot_curve, table


def test_table_pairs_every_row_with_swarmcontrol_on_the_same_seeds():
    records = [
        {"scenario": "toy", "scheme": "SwarmControl", "geo_mean_kbps": [10.0, 20.0, 30.0]},
        {"scenario": "toy", "scheme": "MAPPO (trained on toy)", "geo_mean_kbps": [9.0, 18.0, 30.0],
         "timesteps": 1200, "wall_min": 2.5},
    ]
    lines = table(records, (100, 101, 102)).splitlines()
    assert lines[0].startswith("| scenario | scheme |") and "per seed (100, 101, 102)" in lines[0]
    sc, mappo = lines[2], lines[3]
    assert "| 20.00 ± " in sc and sc.count("|  |") >= 2  # no share or difference against itself
    assert "| 95 % |" in mappo  # 57 / 60
    assert "| -1.00 ± 2.48 |" in mappo  # paired differences -1, -2, 0: mean -1, sd 1, t(2) 4.303 / sqrt(3)
    assert "1,200 timesteps, 2.5 min" in mappo


def test_plot_curve_draws_the_baselines_and_the_curve(tmp_path):
    pytest.importorskip("matplotlib")
    run = tmp_path / "toy_mappo"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"eval_seeds": [200, 201]}))
    (run / "curve.csv").write_text("update,timesteps,mean_episode_return,eval_geo_mean_kbps\n0,0,,5.0\n"
                                   "1,100,-3.0,\n2,200,4.0,7.5\n")
    base = {"swarmcontrol": {"geo_mean_kbps": [8.0, 8.0]}, "no_control": {"geo_mean_kbps": [1.0, 2.0]}}
    out = plot_curve(run, base, "MAPPO on toy")
    assert out == run / "curve.png" and out.stat().st_size > 10_000


def test_bad_transfer_and_seeds_are_refused(tmp_path, capsys):
    assert main(["table", "--root", str(tmp_path), "--transfer", "toy-s3"]) == 2
    assert "--transfer: got 'toy-s3'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["table", "--seeds", "1,x"])
    assert "--seeds: got '1,x'" in capsys.readouterr().err


def test_baselines_are_cached_per_seed_list_and_never_recomputed(tmp_path, monkeypatch):
    import experiments.rl.mappo_report as report

    calls = []

    def fake(opts, scheme, seeds):
        calls.append((opts.scenario, scheme, tuple(seeds)))
        return [float(s) for s in seeds]

    monkeypatch.setattr(report, "scheme_geo_means", fake)
    first = report.baselines(tmp_path, ["toy"], (1, 2), schemes=("swarmcontrol",))
    again = report.baselines(tmp_path, ["toy"], (1, 2), schemes=("swarmcontrol",))
    other = report.baselines(tmp_path, ["toy"], (3,), schemes=("swarmcontrol",))
    assert first == again == {"toy": {"swarmcontrol": {"seeds": [1, 2], "geo_mean_kbps": [1.0, 2.0]}}}
    assert other["toy"]["swarmcontrol"]["geo_mean_kbps"] == [3.0]
    assert calls == [("toy", "swarmcontrol", (1, 2)), ("toy", "swarmcontrol", (3,))]
    assert report.baselines(tmp_path, ["toy"], (1, 2), schemes=("swarmcontrol",)) == first  # both lists kept


def test_a_generated_doc_block_is_replaced_and_a_missing_one_named(tmp_path):
    from experiments.doc_blocks import replace_block

    doc = tmp_path / "rl.md"
    doc.write_text("# RL\nbefore\n<!-- generated:mappo -->\nold table\n<!-- /generated:mappo -->\nafter\n")
    replace_block(doc, "mappo", "| new |\n")
    assert doc.read_text() == ("# RL\nbefore\n<!-- generated:mappo -->\n| new |\n<!-- /generated:mappo -->\n"
                               "after\n")
    with pytest.raises(ValueError, match="no generated block 'bench'"):
        replace_block(doc, "bench", "x")


def test_bad_pairs_are_refused(tmp_path, capsys):
    assert main(["table", "--root", str(tmp_path), "--pair", "a-b"]) == 2
    assert "--pair: got 'a-b'" in capsys.readouterr().err


def test_the_best_checkpoint_is_the_best_validation_score_that_was_saved(tmp_path):
    from experiments.rl.mappo_report import best_checkpoint

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "curve.csv").write_text("update,timesteps,eval_geo_mean_kbps\n0,0,5.0\n1,100,\n2,200,9.0\n3,300,7.0\n"
                                   "4,400,12.0\n")
    for t in (0, 200, 300):  # 400 was evaluated but not saved
        (run / "checkpoints" / f"model_{t}.pt").write_bytes(b"")
    assert best_checkpoint(run) == ("checkpoints/model_200.pt", 200, 9.0)
    assert best_checkpoint(tmp_path / "missing") is None


def test_a_missing_doc_file_is_named(tmp_path):
    from experiments.doc_blocks import check_block

    with pytest.raises(ValueError, match="cannot read it"):
        check_block(tmp_path / "nope.md", "mappo")
