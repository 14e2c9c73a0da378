"""The RL view (`swarm_env.rl_env`): PettingZoo conformance, the slot layout, neutral actions, the
next-hop mask, message scale, infos and bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import swarm_env
from swarm_env.errors import ActionError, LayoutError, ScenarioError
from swarm_env.wrappers import RLLayout, check_compatible
from swarm_env.wrappers.rl_spread import rl_view_rows, structurally_empty


def _rl(scenario: str = "toy", periods: int = 20, **options):
    return swarm_env.rl_env(scenario, max_periods=periods, **options)


def _random_actions(env, obs):
    return {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}


# --- PettingZoo conformance -----------------------------------------------------------------------

@pytest.mark.parametrize("scenario", ["toy", "s3", "s3_fdm"])
def test_parallel_api_and_seed_tests_pass(scenario):
    parallel_api_test(_rl(scenario, periods=25), num_cycles=30)
    parallel_seed_test(lambda: _rl(scenario, periods=12), num_cycles=10)


def test_spaces_are_the_documented_dict_and_the_same_object_for_every_agent():
    env = _rl("s3_fdm")
    first = env.possible_agents[0]
    obs_space, act_space = env.observation_space(first), env.action_space(first)
    lay = env.layout
    assert set(obs_space.spaces) == {"observation", "action_mask"}
    assert obs_space["observation"].shape == (lay.observation_size,) and obs_space["observation"].dtype == np.float32
    assert obs_space["action_mask"].shape == (4, 9) and obs_space["action_mask"].dtype == np.int8
    assert act_space["continuous"].shape == (1 + 4 + 3 + 8,)
    assert list(act_space["discrete"].nvec) == [9, 9, 9, 9, lay.sub_band_choices]  # s3_fdm has sub_band
    assert lay.sub_band_choices == env.scenario.channel.num_channels + 1
    for a in env.possible_agents:
        assert env.observation_space(a) is obs_space and env.action_space(a) is act_space
    obs, _ = env.reset(seed=0)
    for a in env.possible_agents:
        assert obs_space.contains(obs[a])


def test_importing_the_rl_view_needs_no_torch():
    code = "import sys, swarm_env; swarm_env.rl_env('toy').reset(seed=0); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- layout and transfer --------------------------------------------------------------------------

def test_toy_s3_and_swarm32_share_one_layout_so_a_policy_transfers():
    envs = [_rl(name, periods=3) for name in ("toy", "s3", "swarm32")]
    layouts = [e.layout for e in envs]
    assert layouts[0] == layouts[1] == layouts[2]
    for e in envs[1:]:
        check_compatible(layouts[0], e.layout)  # no error
        check_compatible(layouts[0].to_dict(), e.layout)
        a, b = envs[0].possible_agents[0], e.possible_agents[0]
        assert e.observation_space(b) == envs[0].observation_space(a)
        assert e.action_space(b) == envs[0].action_space(a)
    # a fixed linear policy trained on toy's shape acts on swarm32 unchanged
    env = envs[2]
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    weights = rng.normal(0.0, 0.1, (layouts[0].continuous_size, layouts[0].observation_size))
    for _ in range(2):
        actions = {a: {"continuous": np.tanh(weights @ obs[a]["observation"]).astype(np.float32),
                       "discrete": env.neutral_action(a)["discrete"]} for a in env.agents}
        obs, *_ = env.step(actions)


def test_observation_slices_cover_the_vector_once():
    lay = RLLayout(8, 4, 8, 0)
    covered = np.zeros(lay.observation_size, dtype=int)
    for sl in lay.observation_slices().values():
        covered[sl] += 1
    assert (covered == 1).all()
    assert lay.observation_size == 15 + 8 * (11 + 4 + 8) + 4 * 16


def test_more_neighbours_than_slots_keeps_the_strongest_and_the_current_next_hops():
    env = _rl("swarm32", periods=3, neighbor_slots=4)
    obs, _ = env.reset(seed=0)
    inner = env.env._observations()
    sl = env.layout.observation_slices()
    for a in env.possible_agents:
        dict_obs = inner[a]
        ids = list(dict_obs["L3_network"]["neighbor_id"])
        gain = dict_obs["L1_physical"]["gain_db"]
        slots = [env.scenario.node_ids.index(x) for x in env.slot_nodes(a)]
        hops = {int(h) for h in dict_obs["L3_network"]["next_hop"] if h < env.scenario.num_nodes}
        assert hops <= set(slots)  # the node's own next hops are always in view
        kept_gain = [gain[ids.index(v)] for v in slots]
        assert kept_gain == sorted(kept_gain, reverse=True)  # strongest first
        others = [v for v in slots if v not in hops]
        weakest_kept = min((gain[ids.index(v)] for v in others), default=np.inf)
        dropped = [gain[k] for k, v in enumerate(ids) if v not in slots]
        assert all(g <= weakest_kept for g in dropped)
        vec = obs[a]["observation"]
        assert all(vec[sl[f"neighbors[{k}].present"]][0] == 1.0 for k in range(4))


def test_more_sessions_than_slots_keeps_those_the_node_sources_first():
    env = _rl("swarm128", periods=2, session_slots=2)
    env.reset(seed=0)
    sc = env.scenario
    src, _ = sc.session_endpoints()
    for a in env.possible_agents:
        i = sc.node_ids.index(a)
        own = [sc.sessions[s].id for s in np.flatnonzero(src == i)]
        kept = env.slot_sessions(a)
        assert len(kept) == 2 and None not in kept
        assert set(own[:2]) <= set(kept)
        assert list(kept) == sorted(kept, key=[s.id for s in sc.sessions].index)  # listed in index order


# --- observation scale ----------------------------------------------------------------------------

def test_a_unit_message_arrives_at_unit_scale():
    env = _rl("toy")
    obs, _ = env.reset(seed=0)
    lay, sl = env.layout, env.layout.observation_slices()
    msg = lay.continuous_slices()["message"]
    actions = {a: env.neutral_action(a) for a in env.agents}
    actions["C"]["continuous"][msg.start] = 1.0
    actions["C"]["continuous"][msg.start + 1] = -0.5
    obs, *_ = env.step(actions)  # sent during this step, in the inbox the observation after it shows
    k = env.slot_nodes("A").index("C")
    received = obs["A"]["observation"][sl[f"neighbors[{k}].message"]]
    assert received[0] == 1.0 and received[1] == -0.5 and not received[2:].any()
    assert obs["A"]["observation"][sl[f"neighbors[{k}].message_valid"]][0] == 1.0


def test_zeroed_messages_carry_nothing_whatever_the_action_says():
    env = _rl("toy", messages="zeroed")
    env.reset(seed=0)
    lay, sl = env.layout, env.layout.observation_slices()
    msg = lay.continuous_slices()["message"]
    actions = {a: env.neutral_action(a) for a in env.agents}
    for a in env.agents:
        actions[a]["continuous"][msg] = 1.0
    assert not env.dict_action("C", actions["C"])["message"].any()
    obs, *_ = env.step(actions)
    k = env.slot_nodes("A").index("C")
    assert not obs["A"]["observation"][sl[f"neighbors[{k}].message"]].any()
    assert obs["A"]["observation"][sl[f"neighbors[{k}].message_valid"]][0] == 1.0  # the beacon still arrives


def test_features_are_at_physical_scales():
    env = _rl("toy")
    obs, _ = env.reset(seed=0)
    sl = env.layout.observation_slices()
    vec = obs["A"]["observation"]
    assert vec[sl["own.tx_power_rel_db"]][0] == 0.0  # radios start at p_max
    c = env.slot_nodes("A").index("C")  # A (0, 0, 3) and C (6, 1.5, 3) in a 20 m wide room
    assert np.allclose(vec[sl[f"neighbors[{c}].rel_position"]], [6.0 / 20, 1.5 / 20, 0.0], atol=1e-6)
    assert vec[sl["sessions[0].is_source"]][0] == 1.0 and vec[sl["sessions[0].forwards"]][0] == 1.0
    assert vec[sl["sessions[0].hops_to_destination"]][0] == pytest.approx(2 / 4)  # A - C - E
    # the initial source rate 20 kbit/s as 1 + ln(r / R_b) / 10, R_b = 250 kbit/s
    assert vec[sl["sessions[0].source_rate"]][0] == pytest.approx(1 + np.log(20e3 / 250e3) / 10, abs=1e-6)


def test_observation_dims_move_over_a_random_masked_episode_on_s3():
    """The degenerate fraction (std < 1e-3 over every agent and step) with the default slots on s3
    is dominated by slots s3 cannot fill (7 other nodes for 8 neighbour slots, 2 sessions for 4);
    with slots that fit s3 it is under 25 %, and the flat view's is 52.7 % (72 % with 32-float
    messages, the issue's 74 %). `python -m swarm_env.wrappers.rl_spread` prints these figures."""
    rows, env = rl_view_rows("s3", steps=20, seed=0)
    dead = rows.std(axis=0) < 1e-3
    empty = structurally_empty(rows, env.layout)
    assert dead.mean() == pytest.approx(0.513, abs=0.03)
    assert empty.mean() == pytest.approx(0.262, abs=0.01) and dead[empty].all()
    fitted, _ = rl_view_rows("s3", steps=20, seed=0, neighbor_slots=5, session_slots=2)
    assert np.mean(fitted.std(axis=0) < 1e-3) < 0.25
    # what a policy acts on moves: messages and SINRs of neighbours in range, powers, queues
    sl = env.layout.observation_slices()
    for name in ("neighbors[0].message", "neighbors[0].sinr_out_db", "own.tx_power_rel_db",
                 "sessions[0].queue_packets", "sessions[0].forwarded"):
        assert (rows[:, sl[name]].std(axis=0) > 0.05).all(), name


# --- neutral actions ------------------------------------------------------------------------------

@pytest.mark.parametrize("scenario", ["toy", "s3", "s3_fdm"])
def test_neutral_actions_change_what_keep_action_changes(scenario):
    env, ref = _rl(scenario, periods=10), swarm_env.parallel_env(scenario, physics="kinematic", max_periods=10)
    env.reset(seed=3)
    ref.reset(seed=3)
    while env.agents:
        env.step({a: env.neutral_action(a) for a in env.agents})
        ref.step({a: ref.keep_action(a) for a in ref.agents})
        got, want = env.snapshot(), ref.snapshot()
        assert np.array_equal(got.tx_power_w, want.tx_power_w)
        assert np.array_equal(got.routes, want.routes)
        assert np.array_equal(got.source_rate_bps, want.source_rate_bps)
        assert np.array_equal(got.channel, want.channel)
        assert np.array_equal(got.positions_m, want.positions_m)
        assert np.array_equal(got.session_throughput_bps, want.session_throughput_bps)


def test_neutral_action_maps_to_keep_action():
    env = _rl("s3_fdm", periods=4)
    obs, _ = env.reset(seed=0)
    env.step(_random_actions(env, obs))
    for a in env.agents:
        got, want = env.dict_action(a, env.neutral_action(a)), env.env.keep_action(a)
        assert set(got) == set(want)
        for key in want:
            assert np.array_equal(np.asarray(got[key]), np.asarray(want[key])), key


def test_steps_act_in_db_log_rate_and_slots():
    env = _rl("toy", periods=4)
    env.reset(seed=0)
    c = env.layout.continuous_slices()
    action = env.neutral_action("A")
    action["continuous"][c["power_step"]] = -1.0  # -3 dB
    action["continuous"][c["rate_step"].start] = 1.0  # x2 (session slot 0: A-E, A is its source)
    action["discrete"][0] = env.slot_nodes("A").index("D")
    d = env.dict_action("A", action)
    keep = env.env.keep_action("A")
    assert d["tx_power_dbm"][0] == pytest.approx(keep["tx_power_dbm"][0] - 3.0)
    assert d["set_rate"][0] == 1 and d["source_rate_bps"][0] == pytest.approx(2 * 20e3)
    assert d["set_rate"][1] == 0  # B-E is not A's: left to AIMD
    assert d["next_hop"][0] == env.scenario.node_ids.index("D") and d["next_hop"][1] == keep["next_hop"][1]
    action["continuous"][c["power_step"]] = 1.0  # at p_max a step up saturates
    assert env.dict_action("A", action)["tx_power_dbm"][0] == pytest.approx(10.0)


# --- the mask -------------------------------------------------------------------------------------

def test_mask_on_toy_by_hand():
    """toy: A and B source to E through C (A-C-E, B-C-E); in range A-B, A-C, A-D, B-C, B-D, C-D, C-E,
    D-E (A and B do not reach E). D forwards nothing, E is the destination."""
    env = _rl("toy")
    obs, _ = env.reset(seed=0)
    lay = env.layout

    def allowed(agent, session):
        j = env.slot_sessions(agent).index(session)
        row = obs[agent]["action_mask"][j]
        assert row[lay.keep_hop] == 1  # keep is always allowed
        nodes = env.slot_nodes(agent)
        assert all(row[k] == 0 for k, v in enumerate(nodes) if v is None)  # empty slots
        assert agent not in nodes  # a node never occupies its own slot
        return {nodes[k] for k in np.flatnonzero(row[:lay.keep_hop])}

    assert env.slot_sessions("A") == ("A-E", "B-E", None, None)
    assert allowed("A", "A-E") == {"B", "C", "D"}  # E out of range
    assert allowed("A", "B-E") == set()  # A does not forward B-E
    assert allowed("B", "B-E") == {"A", "C", "D"}
    assert allowed("C", "A-E") == {"D", "E"}  # A and B route through C: loops
    assert allowed("C", "B-E") == {"D", "E"}
    assert allowed("D", "A-E") == allowed("D", "B-E") == set()
    assert allowed("E", "A-E") == set()
    for a in env.possible_agents:  # empty session slots: keep only
        assert (obs[a]["action_mask"][2:, :lay.keep_hop] == 0).all()
    # after A moves A-E to D, the route is A-D-E: D may change it, C no longer may
    action = {a: env.neutral_action(a) for a in env.agents}
    action["A"]["discrete"][0] = env.slot_nodes("A").index("D")
    obs, *_ = env.step(action)
    assert env.snapshot().paths[0] == (0, 3, 4)
    assert allowed("D", "A-E") == {"B", "C", "E"}  # A now routes through D: a loop; B's route is B-C-E
    assert allowed("C", "A-E") == set()
    assert allowed("A", "A-E") == {"B", "C", "D"}


def _has_cycle(routes: np.ndarray, session: int, destination: int) -> bool:
    """Walk session's next-hop table from every node; True when some walk revisits a node."""
    for start in range(routes.shape[1]):
        node, seen = start, set()
        while node >= 0 and node != destination:
            if node in seen:
                return True
            seen.add(node)
            node = int(routes[session, node])
    return False


@pytest.mark.parametrize("scenario", ["toy", "s3", "s3_fdm"])
def test_every_masked_in_next_hop_keeps_routes_loop_free(scenario):
    """Exhaustive: at every step of a random masked episode, each masked-in (agent, session, slot)
    choice written alone into the current route table leaves every session's table cycle-free."""
    env = _rl(scenario, periods=40)
    obs, _ = env.reset(seed=3)
    env.action_space(env.possible_agents[0]).seed(3)
    ids = list(env.scenario.node_ids)
    sessions = [s.id for s in env.scenario.sessions]
    _, dst = env.scenario.session_endpoints()
    checked = 0
    while env.agents:
        routes = env.snapshot().routes
        for agent in env.agents:
            i = ids.index(agent)
            nodes = env.slot_nodes(agent)
            for j, sid in enumerate(env.slot_sessions(agent)):
                if sid is None:
                    continue
                s = sessions.index(sid)
                for k in np.flatnonzero(obs[agent]["action_mask"][j][:env.layout.keep_hop]):
                    trial = routes.copy()
                    trial[s, i] = ids.index(nodes[k])
                    assert not _has_cycle(trial, s, int(dst[s])), (scenario, agent, sid, nodes[k])
                    checked += 1
        obs, *_ = env.step(_random_actions(env, obs))
    assert checked > 100  # the episode offered many masked-in hops


@pytest.mark.parametrize("scenario", ["toy", "s3", "swarm32"])
def test_random_masked_policy_never_forms_a_loop(scenario):
    env = _rl(scenario, periods=60 if scenario == "swarm32" else 1000)  # 1 000 steps (swarm32: 60 x 32 agents)
    obs, _ = env.reset(seed=1)
    env.action_space(env.possible_agents[0]).seed(1)
    changed = 0
    src, dst = env.scenario.session_endpoints()
    before = env.snapshot().routes
    while env.agents:
        obs, *_ = env.step(_random_actions(env, obs))
        routes = env.snapshot().routes
        changed += int((routes != before).sum())
        before = routes
        for s in range(len(src)):
            for start in range(env.scenario.num_nodes):  # every node's route ends (no cycle)
                node, seen = start, set()
                while node >= 0 and node != dst[s]:
                    assert node not in seen, (scenario, s, start)
                    seen.add(node)
                    node = int(routes[s, node])
    assert changed > 10  # the policy did re-route


def test_mask_violation_clip_keeps_and_raise_names_the_field():
    env = _rl("toy")
    env.reset(seed=0)
    action = env.neutral_action("C")
    action["discrete"][0] = env.slot_nodes("C").index("A")  # a loop
    assert env.dict_action("C", action)["next_hop"][0] == env.env.keep_action("C")["next_hop"][0]
    strict = _rl("toy", mask_violation="raise")
    strict.reset(seed=0)
    with pytest.raises(ActionError) as err:
        strict.step({a: (action if a == "C" else strict.neutral_action(a)) for a in strict.agents})
    message = str(err.value)
    assert err.value.field == "actions['C'].discrete[0]"
    assert "session 'A-E'" in message and "loop" in message and "(8 = keep)" in message
    d, e = strict.slot_nodes("C").index("D"), strict.slot_nodes("C").index("E")
    assert f"allowed: {min(d, e)}, {max(d, e)}, 8" in message
    empty = strict.neutral_action("A")
    empty["discrete"][2] = 0  # session slot 2 is empty on toy
    with pytest.raises(ActionError, match="empty session slot"):
        strict.dict_action("A", empty)


# --- infos ----------------------------------------------------------------------------------------

def test_infos_carry_the_agents_metrics_and_the_network_summary_on_request():
    env = _rl("toy", global_info=True)
    _, infos = env.reset(seed=0)
    assert set(infos["A"]) >= {"throughput_bps", "tx_power_dbm", "queue_bits", "next_hops", "out_link_sinr_db"}
    for _ in range(3):
        *_, infos = env.step({a: env.neutral_action(a) for a in env.agents})
    snap = env.snapshot()
    a = infos["A"]
    assert a["throughput_bps"] == pytest.approx(snap.session_throughput_bps[0])
    assert a["tx_power_dbm"] == pytest.approx(10 * np.log10(snap.tx_power_w[0] * 1e3))
    assert a["queue_bits"] == pytest.approx(snap.queues_bits[:, 0].sum())
    assert a["next_hops"] == {"A-E": "C"}
    assert a["out_link_sinr_db"]["A-E"] == pytest.approx(10 * np.log10(snap.sinr[0, 2]))
    assert infos["C"]["next_hops"] == {"A-E": "E", "B-E": "E"} and infos["D"]["next_hops"] == {}
    net = infos["D"]["network"]
    rates = snap.session_throughput_bps
    assert net["session_throughput_bps"] == {"A-E": pytest.approx(rates[0]), "B-E": pytest.approx(rates[1])}
    assert net["sum_log_rate"] == pytest.approx(np.sum(np.log(np.maximum(rates, 1.0) / 1e3)))
    assert net["min_session_rate_bps"] == pytest.approx(rates.min())
    assert "network" not in _rl("toy").reset(seed=0)[1]["A"]


def test_a_failed_node_terminates_and_its_hops_are_masked_out():
    env = _rl("toy")
    obs, _ = env.reset(seed=0)
    env.fail_node("C")
    obs, _, terminations, _, infos = env.step({a: env.neutral_action(a) for a in env.agents})
    assert terminations["C"] and infos["C"]["failed"] and "C" not in env.agents
    row = obs["A"]["action_mask"][0]
    assert row[env.slot_nodes("A").index("C")] == 0  # a failed node is out of everyone's range
    env.step({a: env.neutral_action(a) for a in env.agents})


# --- bad input ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("options", "field", "text"), [
    ({"neighbour_slots": 8}, "neighbour_slots", "unknown rl_env option"),
    ({"neighbor_slots": 0}, "neighbor_slots", "an integer >= 1"),
    ({"session_slots": 2.5}, "session_slots", "an integer >= 1"),
    ({"mask_violation": "ignore"}, "mask_violation", "'clip', 'raise'"),
    ({"global_info": "yes"}, "global_info", "True, False"),
    ({"power_step_db": -1.0}, "power_step_db", "> 0"),
    ({"messages": "off"}, "messages", "'on', 'zeroed'"),
    ({"message_size": -1}, "message_size", "an integer >= 0"),
])
def test_bad_options_raise_one_error_naming_the_option(options, field, text):
    with pytest.raises(ScenarioError) as err:
        swarm_env.rl_env("toy", **options)
    assert err.value.field == field and text in str(err.value)


def test_layouts_that_do_not_fit_raise_naming_the_field():
    base = RLLayout(8, 4, 8, 0)
    check_compatible(base, RLLayout(8, 4, 8, 0))
    for other, field in [(RLLayout(4, 4, 8, 0), "neighbor_slots"), (RLLayout(8, 2, 8, 0), "session_slots"),
                         (RLLayout(8, 4, 32, 0), "message_size"), (RLLayout(8, 4, 8, 4), "sub_band_choices"),
                         (RLLayout(8, 4, 8, 0, version="rl-v0"), "version")]:
        with pytest.raises(LayoutError) as err:
            check_compatible(base, other)
        assert err.value.field == f"layout.{field}" and "allowed:" in str(err.value)
    with pytest.raises(LayoutError, match=r"layout\.neighbor_slots: got 4; allowed: 8"):
        check_compatible(base.to_dict(), _rl("toy", neighbor_slots=4).layout)
    with pytest.raises(LayoutError, match=r"layout\.slots"):
        check_compatible({**base.to_dict(), "slots": 3}, base)
    with pytest.raises(LayoutError, match=r"layout\.session_slots"):
        check_compatible({"neighbor_slots": 8, "message_size": 8, "sub_band_choices": 0}, base)
    with pytest.raises(LayoutError, match=r"layout\.sub_band_choices: got 4; allowed: 0"):
        check_compatible(_rl("s3").layout, _rl("s3_fdm").layout)


@pytest.mark.parametrize(("action", "field"), [
    ({"continuous": np.zeros(16)}, "actions['A']"),
    ({"continuous": np.zeros(3), "discrete": np.full(4, 8)}, "actions['A'].continuous"),
    ({"continuous": np.full(16, np.nan), "discrete": np.full(4, 8)}, "actions['A'].continuous"),
    ({"continuous": np.zeros(16), "discrete": np.full(4, 9)}, "actions['A'].discrete"),
    ({"continuous": np.zeros(16), "discrete": np.full(4, 0.5)}, "actions['A'].discrete"),
    ({"continuous": np.zeros(16), "discrete": "keep"}, "actions['A'].discrete"),
])
def test_bad_actions_raise_one_error_naming_the_field(action, field):
    env = _rl("toy")
    env.reset(seed=0)
    with pytest.raises(ActionError) as err:
        env.step({a: (action if a == "A" else env.neutral_action(a)) for a in env.agents})
    assert err.value.field == field and "allowed:" in str(err.value)


def test_out_of_box_steps_are_clipped_unless_the_env_raises():
    env = _rl("toy")
    env.reset(seed=0)
    action = env.neutral_action("A")
    action["continuous"][0] = -5.0
    assert env.dict_action("A", action)["tx_power_dbm"][0] == pytest.approx(10.0 - 3.0)
    strict = _rl("toy", action_out_of_bounds="raise")
    strict.reset(seed=0)
    with pytest.raises(ActionError, match=r"continuous\[0\] \(power_step\[0\]\): got -5.0; allowed: a number in"):
        strict.dict_action("A", action)


def test_unknown_agents_and_steps_before_reset_are_refused():
    env = _rl("toy")
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(ActionError, match="actions: got 'Z'"):
        env.step({"Z": env.neutral_action("A")})
    with pytest.raises(ActionError, match="agent: got 'Z'"):
        env.neutral_action("Z")
