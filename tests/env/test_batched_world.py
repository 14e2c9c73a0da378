"""The batched world equals B single `SwarmWorld`s (the independent reference) at every step: the
same seeds, the same random commands (powers, routes with loops and breaks, rates, motion, sub-band
requests, messages), message loss, a node failed mid-run, and worlds reset on their own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import swarm_env
from swarm_env.batched.commands import BatchedCommands
from swarm_env.batched.world import BatchedWorld
from swarm_env.environment.actions import Commands
from swarm_env.environment.config import EnvConfig
from swarm_env.environment.world import SwarmWorld
from swarm_env.errors import ActionError, ScenarioError, SwarmEnvError

TOL = 1e-9


def _scenario(name):
    if name == "swarm32":
        return swarm_env.scenarios.get("swarm32")
    return swarm_env.scenarios.get(name)


def _commands(rng, world, sc, config, fdm) -> Commands:
    """Random commands against a single world's current state."""
    n, s = sc.num_nodes, len(sc.sessions)
    p_min, p_max = sc.power_limits_dbm()
    next_hop = world.next_hop.copy()
    change = rng.random(next_hop.shape) < 0.08
    next_hop[change] = rng.integers(-1, n, int(change.sum()))
    next_hop[next_hop == np.arange(n)] = -1
    mode = rng.choice(3, n, p=[0.5, 0.3, 0.2])
    lo, hi = np.asarray(sc.bounds.min_m), np.asarray(sc.bounds.max_m)
    sub_band = None
    if fdm and rng.random() < 0.5:
        sub_band = np.where(rng.random(n) < 0.3, rng.integers(0, sc.channel.num_channels, n), -1)
    return Commands(
        motion_mode=mode, velocity_mps=rng.normal(0.0, 1.5, (n, 3)), position_m=rng.uniform(lo, hi, (n, 3)),
        tx_power_dbm=rng.uniform(p_min - 2.0, p_max + 1.0), next_hop=next_hop,
        set_rate=rng.random(s) < 0.5, source_rate_bps=rng.uniform(1e3, 3e5, s),
        messages=rng.normal(0.0, 1.0, (n, config.message_size)).astype(np.float32), sub_band=sub_band)


def _assert_snapshot_equal(got, want, where):
    for field in dataclasses.fields(want):
        a, b = getattr(got, field.name), getattr(want, field.name)
        if isinstance(b, np.ndarray):
            assert a.shape == b.shape, (where, field.name)
            if b.dtype.kind in "fc":
                np.testing.assert_allclose(a, b, rtol=TOL, atol=1e-300, err_msg=f"{where} {field.name}")
            else:
                np.testing.assert_array_equal(a, b, err_msg=f"{where} {field.name}")
        elif isinstance(b, float):
            assert a == pytest.approx(b, rel=TOL, abs=1e-12), (where, field.name)
        else:
            assert a == b, (where, field.name)


def _assert_views_equal(batched, k, single, where):
    got, want = batched.view_inputs(k), single.view_inputs()
    for field in dataclasses.fields(want):
        a, b = getattr(got, field.name), getattr(want, field.name)
        if field.name == "inbox":
            for part in ("values", "valid", "age_steps"):
                np.testing.assert_array_equal(getattr(a, part), getattr(b, part), err_msg=f"{where} inbox.{part}")
        elif isinstance(b, np.ndarray):
            np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=TOL, atol=1e-300,
                                       err_msg=f"{where} view {field.name}")
        else:
            assert a == b, (where, field.name)


def _run(name, worlds, periods, *, fail_at=None, reset_at=None):
    sc = _scenario(name)
    config = EnvConfig(physics="kinematic", message_loss=0.3, message_size=4)
    fdm = sc.channel.mac == "fdm"
    seeds = [11 + 7 * k for k in range(worlds)]
    batched = BatchedWorld(sc, config, worlds)
    batched.reset(seeds)
    singles = [SwarmWorld(sc, config) for _ in range(worlds)]
    for single, seed in zip(singles, seeds, strict=True):
        single.reset(seed)
    rng = np.random.default_rng(5)
    relay = next(i for i, nd in enumerate(sc.nodes) if nd.role == "relay")
    for k, single in enumerate(singles):
        _assert_snapshot_equal(batched.snapshot(k), single.snapshot(), f"{name} reset world {k}")
    for period in range(periods):
        if period == fail_at:
            batched.fail(1, relay)
            singles[1].fail(relay)
        if period == reset_at:
            again = [0, worlds - 1]
            batched.reset_worlds(again, [500, 501])
            singles[0].reset(500)
            singles[-1].reset(501)
        commands = [_commands(rng, single, sc, config, fdm) for single in singles]
        batched.step(BatchedCommands.stack(commands))
        for single, command in zip(singles, commands, strict=True):
            single.step(command)
        for k, single in enumerate(singles):
            where = f"{name} period {period} world {k}"
            _assert_snapshot_equal(batched.snapshot(k), single.snapshot(), where)
            _assert_views_equal(batched, k, single, where)
    return batched


@pytest.mark.parametrize("name", ["s1", "s3", "s5", "s3_fdm", "s5_fdm"])
def test_batched_world_equals_single_worlds_every_step(name):
    batched = _run(name, worlds=4, periods=14, fail_at=4, reset_at=9)
    assert batched.failed[1].any() and not batched.failed[0].any()


def test_batched_world_equals_single_worlds_on_a_32_drone_swarm():
    _run("swarm32", worlds=3, periods=6, fail_at=2, reset_at=4)


def test_the_test_sees_a_difference():
    """The comparison is not vacuous: a world stepped with other commands differs from its single twin."""
    sc = _scenario("s3")
    config = EnvConfig(physics="kinematic")
    batched = BatchedWorld(sc, config, 2)
    batched.reset([3, 3])
    single = SwarmWorld(sc, config)
    single.reset(3)
    rng = np.random.default_rng(0)
    command = _commands(rng, single, sc, config, False)
    other = dataclasses.replace(command, tx_power_dbm=command.tx_power_dbm - 6.0)
    batched.step(BatchedCommands.stack([command, other]))
    single.step(command)
    _assert_snapshot_equal(batched.snapshot(0), single.snapshot(), "same")
    with pytest.raises(AssertionError):
        _assert_snapshot_equal(batched.snapshot(1), single.snapshot(), "other")


def test_bad_input_is_named():
    sc = _scenario("s3")
    with pytest.raises(SwarmEnvError, match="num_worlds"):
        BatchedWorld(sc, EnvConfig(physics="kinematic"), 0)
    with pytest.raises(ScenarioError, match="physics"):
        BatchedWorld(sc, EnvConfig(physics="pybullet"), 2)
    with pytest.raises(ScenarioError, match="physics_hz"):
        BatchedWorld(sc, EnvConfig(physics="kinematic", physics_hz=7.3), 2)
    world = BatchedWorld(sc, EnvConfig(physics="kinematic"), 2)
    with pytest.raises(SwarmEnvError, match="seed"):
        world.reset([1, 2, 3])
    world.reset(0)
    with pytest.raises(SwarmEnvError, match="world"):
        world.snapshot(2)
    with pytest.raises(SwarmEnvError, match="worlds"):
        world.reset_worlds([0, 0], [1, 2])
    single = SwarmWorld(sc, EnvConfig(physics="kinematic"))
    single.reset(0)
    command = _commands(np.random.default_rng(0), single, sc, EnvConfig(), False)
    with pytest.raises(ActionError, match=r"commands\.motion_mode\.shape"):
        world.step(BatchedCommands.stack([command]))
