"""Shared helpers for the environment tests."""

from __future__ import annotations

import types

import pytest

import swarm_env


def env_module(physics: str, scenario: str = "toy") -> types.SimpleNamespace:
    """A module-like object with ``env`` and ``parallel_env``, as PettingZoo's test functions expect."""

    def parallel_env(**options):
        return swarm_env.parallel_env(scenario, physics=physics, **options)

    def aec_env(**options):
        return swarm_env.env(scenario, physics=physics, **options)

    return types.SimpleNamespace(parallel_env=parallel_env, env=aec_env)


@pytest.fixture
def make_env_module():
    return env_module
