"""The batched RL env equals B single RL envs (`swarm_env.rl_env`, the independent reference): same
seeds, the same random masked actions per world (power and rate steps, velocities, messages, next
hops, sub-bands), message loss, a failed node, and worlds that auto-reset after ``max_cycles``."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from swarm_env.errors import ActionError, ScenarioError, SwarmEnvError


def _random_action(rng, single, agent, obs):
    lay = single.layout
    size = lay.continuous_size
    cont = rng.uniform(-1.3, 1.3, size) * (rng.random(size) < 0.5)
    mask = obs[agent]["action_mask"]
    disc = [int(rng.choice(np.flatnonzero(mask[j]))) for j in range(lay.session_slots)]
    nvec = lay.discrete_nvec
    disc += [int(rng.integers(0, nvec[k])) for k in range(lay.session_slots, len(nvec))]
    return {"continuous": cont.astype(np.float32), "discrete": np.array(disc, dtype=np.int64)}


def _compare_obs(batched_obs, single_obs, k, where):
    for agent, value in single_obs.items():
        np.testing.assert_allclose(batched_obs[agent]["observation"][k], value["observation"], rtol=1e-6, atol=1e-7,
                                   err_msg=f"{where} {agent} observation")
        np.testing.assert_array_equal(batched_obs[agent]["action_mask"][k], value["action_mask"],
                                      err_msg=f"{where} {agent} action_mask")


def _run(name, worlds, periods, *, fail=None, **options):
    options = {"message_loss": 0.3, **options}
    seed = 40
    batched = swarm_env.batched_env(name, num_worlds=worlds, **options)
    singles = [swarm_env.rl_env(name, **options) for _ in range(worlds)]
    b_obs, _ = batched.reset(seed=seed)
    s_obs = [single.reset(seed=seed + k)[0] for k, single in enumerate(singles)]
    episodes = [0] * worlds
    rng = np.random.default_rng(9)
    agents = batched.possible_agents
    resets = 0
    for period in range(periods):
        for k in range(worlds):
            _compare_obs(b_obs, s_obs[k], k, f"{name} period {period} world {k}")
        if fail is not None and period == fail[0]:
            relay = next(nd.id for nd in batched.scenario.nodes if nd.role == "relay")
            batched.fail_node(fail[1], relay)
            singles[fail[1]].fail_node(relay)
        per_world = [{a: _random_action(rng, singles[k], a, s_obs[k]) if a in s_obs[k]
                      else singles[k].neutral_action(a) for a in agents} for k in range(worlds)]
        actions = {a: {key: np.stack([per_world[k][a][key] for k in range(worlds)])
                       for key in ("continuous", "discrete")} for a in agents}
        b_obs, b_rew, b_term, b_trunc, infos = batched.step(actions)
        for k, single in enumerate(singles):
            live = {a: per_world[k][a] for a in single.agents}
            obs, rew, term, trunc, _ = single.step(live)
            for a in rew:
                assert b_rew[a][k] == pytest.approx(rew[a], rel=1e-9, abs=1e-12), (period, k, a)
                assert bool(b_term[a][k]) == term[a] and bool(b_trunc[a][k]) == trunc[a], (period, k, a)
            np.testing.assert_allclose(infos["session_throughput_bps"][k], single.snapshot().session_throughput_bps,
                                       rtol=1e-9, atol=1e-9, err_msg=f"period {period} world {k} throughput")
            if not single.agents:  # the episode ended: the batched world has already started the next one
                assert infos["episode_done"][k]
                _compare_obs(infos["final_observation"], obs, k, f"{name} final world {k}")
                episodes[k] += 1
                resets += 1
                obs, _ = single.reset(seed=seed + k + worlds * episodes[k])
            else:
                assert not infos["episode_done"][k]
            s_obs[k] = obs
    return batched, resets


@pytest.mark.parametrize(("name", "options"), [
    ("s1", {}), ("s3", {"reward_split": "local"}), ("s5", {}), ("s3_fdm", {}),
    ("toy", {"next_hop_mask": "local", "messages": "zeroed"}),
])
def test_batched_rl_env_equals_single_rl_envs(name, options):
    batched, resets = _run(name, 3, 12, fail=(3, 1), max_cycles=5, **options)
    assert resets == 6  # every world ended two episodes and went on
    assert batched.alive[1].all()  # the failed node came back with its world's reset


def test_batched_rl_env_on_a_32_drone_swarm_with_few_slots():
    _run("swarm32", 2, 5, session_slots=2, neighbor_slots=4, max_cycles=3)


def test_failed_agent_terminates_once_and_stays_out():
    env = swarm_env.batched_env("s3", num_worlds=2)
    env.reset(seed=0)
    actions = {a: env.neutral_actions() for a in env.possible_agents}
    env.fail_node(0, "R1")
    _, _, term, _, infos = env.step(actions)
    assert term["R1"].tolist() == [True, False]
    assert not infos["alive"][0, env.possible_agents.index("R1")]
    _, _, term, _, _ = env.step(actions)
    assert term["R1"].tolist() == [False, False]


def test_bad_input_is_named():
    with pytest.raises(SwarmEnvError, match="num_worlds"):
        swarm_env.batched_env("s3", num_worlds=0)
    with pytest.raises(ScenarioError, match="backend: got 'jax'"):
        swarm_env.batched_env("s3", num_worlds=2, backend="jax")
    with pytest.raises(ScenarioError, match="device"):
        swarm_env.batched_env("s3", num_worlds=2, backend="numpy", device="cuda:0")
    with pytest.raises(ScenarioError, match="physics"):
        swarm_env.batched_env("s3", num_worlds=2, physics="pybullet")
    env = swarm_env.batched_env("s3", num_worlds=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    actions = {a: env.neutral_actions() for a in env.possible_agents}
    actions["S1"] = {"continuous": np.full((2, env.layout.continuous_size), np.nan),
                     "discrete": actions["S1"]["discrete"]}
    with pytest.raises(ActionError, match=r"actions\['S1'\]\.continuous\[world 0, 0\]"):
        env.step(actions)
    actions["S1"] = {"continuous": np.zeros((2, env.layout.continuous_size)),
                     "discrete": np.full((2, len(env.layout.discrete_nvec)), 99)}
    with pytest.raises(ActionError, match=r"actions\['S1'\]\.discrete\[world 0, 0\]"):
        env.step(actions)
    with pytest.raises(ActionError, match="actions"):
        env.step({a: v for a, v in actions.items() if a != "S2"})
    with pytest.raises(ScenarioError, match="world"):
        env.fail_node(5, "R1")


def test_a_masked_out_next_hop_raises_naming_world_agent_and_slot_when_asked():
    env = swarm_env.batched_env("s3", num_worlds=2, mask_violation="raise")
    obs, _ = env.reset(seed=0)
    actions = {a: env.neutral_actions() for a in env.possible_agents}
    # the destination D1 forwards nothing: any next-hop choice in its first session slot is ruled out
    mask = obs["D1"]["action_mask"][1, 0]
    ruled_out = int(np.flatnonzero(mask[:-1] == 0)[0])
    actions["D1"]["discrete"][1, 0] = ruled_out
    with pytest.raises(ActionError, match=r"actions\['D1'\]\.discrete\[world 1, 0\].*ruled out|forward"):
        env.step(actions)


def test_out_of_bounds_continuous_raises_when_asked_and_is_clipped_by_default():
    strict = swarm_env.batched_env("s3", num_worlds=2, action_out_of_bounds="raise")
    strict.reset(seed=0)
    actions = {a: strict.neutral_actions() for a in strict.possible_agents}
    actions["R1"]["continuous"][0, 0] = 1.5
    with pytest.raises(ActionError, match=r"power_step"):
        strict.step(actions)
    loose = swarm_env.batched_env("s3", num_worlds=2)
    loose.reset(seed=0)
    clipped = {a: loose.neutral_actions() for a in loose.possible_agents}
    clipped["R1"]["continuous"][0, 0] = -1.5  # clipped to -1: one power step down
    loose.step(clipped)
    single = swarm_env.rl_env("s3")
    single.reset(seed=0)
    one = {a: single.neutral_action(a) for a in single.possible_agents}
    one["R1"]["continuous"][0] = -1.0
    single.step(one)
    r1 = loose.possible_agents.index("R1")
    assert loose.snapshot(0).tx_power_w[r1] == pytest.approx(single.snapshot().tx_power_w[r1], rel=1e-12)
    assert loose.snapshot(0).tx_power_w[r1] < loose.snapshot(1).tx_power_w[r1]  # world 1 kept full power


def test_objective_switching_matches_the_single_env():
    env = swarm_env.batched_env("s3", num_worlds=2)
    single = swarm_env.rl_env("s3")
    env.reset(seed=4)
    single.reset(seed=4)
    neutral = {a: env.neutral_actions() for a in env.possible_agents}
    one = {a: single.neutral_action(a) for a in single.possible_agents}
    env.step(neutral)
    single.step(one)
    env.set_objective("min_power")
    single.set_objective("min_power")
    _, rewards, _, _, _ = env.step(neutral)
    _, want, _, _, _ = single.step(one)
    for a in single.possible_agents:
        assert rewards[a][0] == pytest.approx(want[a], rel=1e-9)
    assert env.snapshot(0).objective == "min_power"
    with pytest.raises(ScenarioError, match="objective"):
        env.set_objective("fastest")
    with pytest.raises(ScenarioError, match="render_mode"):
        swarm_env.batched_env("s3", num_worlds=2, render_mode="human")
