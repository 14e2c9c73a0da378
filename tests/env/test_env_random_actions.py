"""Random valid action sequences never crash the env and keep observations finite and in their spaces."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarm_env

_ENV = swarm_env.parallel_env("toy", physics="kinematic", max_periods=10_000, message_size=4)


def _all_finite(tree) -> bool:
    if isinstance(tree, dict):
        return all(_all_finite(v) for v in tree.values())
    return bool(np.all(np.isfinite(np.asarray(tree, dtype=float))))


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), steps=st.integers(1, 4))
def test_random_valid_action_sequences(seed, steps):
    env = _ENV
    obs, _ = env.reset(seed=seed % 17)
    rng_seed = seed
    for t in range(steps):
        actions = {}
        for i, a in enumerate(env.agents):
            space = env.action_space(a)
            space.seed(rng_seed + 31 * t + i)
            actions[a] = space.sample()
        obs, rewards, *_ = env.step(actions)
        for a, o in obs.items():
            assert _all_finite(o), a
            assert env.observation_space(a).contains(o), a
            assert np.isfinite(rewards[a])
