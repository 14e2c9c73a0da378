"""The Ray engine on a local Ray instance gives the same runs as the local pool."""

from __future__ import annotations

import pytest

from experiments.engines import run_specs
from experiments.episode import execute
from experiments.spec import RunSpec
from experiments.store import ResultStore


@pytest.mark.slow
def test_ray_engine_local_instance(tmp_path):
    pytest.importorskip("ray")
    specs = [RunSpec(study="t", scenario="toy", controller="best_response", seed=s, periods=3, window=2)
             for s in range(2)]
    on_ray, local = ResultStore(tmp_path / "ray"), ResultStore(tmp_path / "local")
    outcome = run_specs(specs, on_ray, execute, engine="ray", workers=2, progress=False)
    assert sorted(outcome.executed) == sorted(s.key for s in specs) and not outcome.errors
    run_specs(specs, local, execute, workers=1, progress=False)
    for spec in specs:
        assert on_ray.load_run(spec.key)["summary"]["throughput_bps"] == pytest.approx(
            local.load_run(spec.key)["summary"]["throughput_bps"])
    resumed = run_specs(specs, on_ray, execute, engine="ray", workers=2, resume=True, progress=False)
    assert sorted(resumed.skipped) == sorted(s.key for s in specs) and not resumed.executed
