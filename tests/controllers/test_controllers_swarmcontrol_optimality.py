"""SwarmControl on the env against the centralized reference (issue 4: within 2 % on s3, fixed positions).

The node programs run in the env's loop: observations in, actions out, prices only through the env's
message channel. With ``prices="model"`` they price links by the NCP's capacity model, so their
operating point is comparable with `solve_centralized` on the same NCP (physical + transport layers,
the env's start-up routes, the true gains at t = 0 of the same seed).
"""

from __future__ import annotations

import numpy as np
import pytest

import controllers
import swarm_env
from decomposition import Directive, NetworkState, solve_centralized

DIRECTIVE = Directive(objective="max_log_rate", layers=("physical", "transport"))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_s3_objective_within_two_percent_of_the_centralized_optimum(seed):
    env = swarm_env.parallel_env("s3", physics="kinematic", max_periods=200, message_size=34)
    policies = controllers.make_policies("swarmcontrol", env, directive=DIRECTIVE, scenario=env.scenario,
                                         prices="model")
    trace = controllers.run_episode(env, policies, seed=seed)
    best = solve_centralized(DIRECTIVE, env.scenario, NetworkState.from_snapshot(trace.snapshots[0]))
    rates = np.array([snap.source_rate_bps for snap in trace.snapshots])
    objective = np.log(rates).sum(axis=1)[-20:].mean()  # Σ log r_s of the rates the sources set
    print(f"s3 seed {seed}: centralized U* = {best.value:.4f}, SwarmControl U = {objective:.4f} "
          f"({100 * (objective - best.value) / abs(best.value):+.2f} %)")
    assert abs(objective - best.value) <= 0.02 * abs(best.value)
