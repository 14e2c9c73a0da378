"""The batched radio equals B single `RadioModel`s, world by world, given the same generators.

Independent reference: B `RadioModel` objects (the single env's radio), each reset with world k's
generator and evaluated on world k's positions, powers, transmit flags and sub-bands."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import swarm_env
from swarm_env.batched import BatchedRadioModel
from swarm_env.benchmark import large_swarm
from swarm_env.errors import ActionError, SwarmEnvError
from swarm_env.radio.model import RadioModel

B = 4


def _scenario(name: str):
    return large_swarm(60, 8, seed=2) if name == "obstacles60" else swarm_env.scenarios.get(name)


def _pair(sc, channel=None):
    params = channel or sc.channel
    lo, hi, loss = sc.obstacle_arrays()
    batched = BatchedRadioModel(params, lo, hi, loss, num_worlds=B)
    singles = [RadioModel(params, lo, hi, loss, num_threads=1) for _ in range(B)]
    n = sc.num_nodes
    batched.reset(n, [np.random.default_rng(100 + k) for k in range(B)])
    for k, single in enumerate(singles):
        single.reset(n, np.random.default_rng(100 + k))
    return batched, singles


def _inputs(sc, rng, params):
    n = sc.num_nodes
    pos = sc.initial_positions_m()[None] + rng.normal(0.0, 2.0, (B, n, 3))
    pos[..., 2] = np.abs(pos[..., 2]) + 0.5
    power = rng.uniform(0.0, 0.1, (B, n))
    transmitting = rng.random((B, n)) < 0.6
    channel = rng.integers(0, params.num_channels, (B, n))
    return pos, power, transmitting, channel


def _assert_world_equal(state, single_state):
    np.testing.assert_array_equal(state.gain, single_state.gain)  # float32, bit for bit
    for field in ("interference_w", "sinr", "goodput_bps"):
        np.testing.assert_allclose(getattr(state, field), getattr(single_state, field), rtol=1e-12, atol=0.0,
                                   err_msg=field)
    np.testing.assert_allclose(state.capacity_bps, single_state.capacity_bps, rtol=1e-6, atol=0.0)


@pytest.mark.parametrize("name", ["s1", "s3", "s5", "s3_fdm", "swarm32", "obstacles60"])
def test_batched_radio_equals_b_single_models_as_nodes_move(name):
    sc = _scenario(name)
    batched, singles = _pair(sc)
    rng = np.random.default_rng(7)
    pos, power, transmitting, channel = _inputs(sc, rng, sc.channel)
    for step in range(3):
        if step == 1:  # a few nodes move in every world (the NLOS caches re-cast only those)
            moving = rng.random((B, sc.num_nodes)) < 0.3
            pos = pos + moving[..., None] * rng.normal(0.0, 3.0, pos.shape)
        state = batched.evaluate(pos, power, transmitting, channel)
        assert state.gain.shape == (B, sc.num_nodes, sc.num_nodes)
        for k, single in enumerate(singles):
            _assert_world_equal(state.world(k), single.evaluate(pos[k], power[k], transmitting[k], channel[k]))
        power = power * rng.uniform(0.5, 1.5, power.shape)


def test_rician_fading_is_drawn_per_world_from_its_own_stream():
    sc = swarm_env.scenarios.get("s3")
    params = replace(sc.channel, fading="rician", shadowing_sigma_db=4.0)
    batched, singles = _pair(sc, params)
    pos, power, transmitting, channel = _inputs(sc, np.random.default_rng(3), params)
    for _ in range(2):  # a fresh draw each call, from each world's spawned generator
        state = batched.evaluate(pos, power, transmitting, channel)
        for k, single in enumerate(singles):
            _assert_world_equal(state.world(k), single.evaluate(pos[k], power[k], transmitting[k], channel[k]))
    assert not np.array_equal(state.gain[0], state.gain[1])  # worlds are independent repetitions


def test_worlds_with_one_seed_are_identical_and_other_seeds_differ():
    sc = swarm_env.scenarios.get("s1")
    lo, hi, loss = sc.obstacle_arrays()
    model = BatchedRadioModel(sc.channel, lo, hi, loss, num_worlds=3)
    model.reset(sc.num_nodes, [np.random.default_rng(s) for s in (5, 5, 6)])
    pos = np.repeat(sc.initial_positions_m()[None], 3, axis=0)
    gain = model.gain(pos)
    np.testing.assert_array_equal(gain[0], gain[1])
    assert sc.channel.shadowing_sigma_db == 0 or not np.array_equal(gain[0], gain[2])


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "4"])
def test_num_worlds_must_be_a_positive_integer(bad):
    sc = swarm_env.scenarios.get("s1")
    with pytest.raises(SwarmEnvError, match=r"num_worlds: got .*allowed: an integer >= 1"):
        BatchedRadioModel(sc.channel, *sc.obstacle_arrays(), num_worlds=bad)


def test_bad_batched_inputs_name_the_field():
    sc = swarm_env.scenarios.get("s3")
    batched, _ = _pair(sc)
    pos, power, transmitting, channel = _inputs(sc, np.random.default_rng(0), sc.channel)
    with pytest.raises(ActionError, match=r"positions_m.shape"):
        batched.evaluate(pos[:2], power, transmitting, channel)
    bad_power = power.copy()
    bad_power[1, 2] = -1.0
    with pytest.raises(ActionError, match=r"tx_power_w\[1, 2\]: got -1.0"):
        batched.evaluate(pos, bad_power, transmitting, channel)
    bad_channel = channel.copy()
    bad_channel[3, 0] = sc.channel.num_channels
    with pytest.raises(ActionError, match=r"channel\[3, 0\]"):
        batched.evaluate(pos, power, transmitting, bad_channel)
    with pytest.raises(SwarmEnvError, match=r"rngs: got .2 generators.; allowed: one per world"):
        batched.reset(sc.num_nodes, [np.random.default_rng(0)] * 2)


def test_radio_range_over_a_batch_equals_each_world():
    from swarm_env.radio.range import in_radio_range

    sc = swarm_env.scenarios.get("s3")
    batched, _ = _pair(sc)
    pos, *_ = _inputs(sc, np.random.default_rng(4), sc.channel)
    gain = batched.gain(pos)
    p_max = np.random.default_rng(1).uniform(0.01, 0.1, sc.num_nodes)
    reach = in_radio_range(gain, p_max, batched.noise_w, 6.0)
    assert reach.shape == gain.shape and reach.any() and not reach.all()
    for k in range(B):
        np.testing.assert_array_equal(reach[k], in_radio_range(gain[k], p_max, batched.noise_w, 6.0))
        assert not np.diagonal(reach[k]).any()
