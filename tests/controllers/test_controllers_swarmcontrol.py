"""SwarmControl policy: action space, information locality, throughput on s3, failures, re-programming."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import controllers
import swarm_env
from controllers.observation_inputs import ObservationCodec
from controllers.swarmcontrol import SwarmControlPolicy
from decomposition.directive import Directive

MESSAGE_SIZE = 34  # s3: 26 floats of the layout (2 sessions, 3 sub-channels) + 8 of the route trailer


def _env(name: str = "s3", periods: int = 30, message_size: int = MESSAGE_SIZE):
    return swarm_env.parallel_env(name, physics="kinematic", max_periods=periods, message_size=message_size)


def _reset(env, seed: int = 0, **options):
    obs, _ = env.reset(seed=seed)
    policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario, **options)
    for agent, policy in policies.items():
        policy.reset(agent, controllers.spec_for(env, agent))
    return obs, policies


def _in_space(env, agent, action) -> bool:
    space = env.action_space(agent)
    return space.contains({k: (np.asarray(v, dtype=space[k].dtype) if k != "motion_mode" else v)
                           for k, v in action.items()})


def test_actions_stay_inside_the_action_space_over_30_steps():
    env = _env(periods=30)
    policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=0)
    assert len(trace.actions) == 30
    for actions in trace.actions:
        for agent, action in actions.items():
            assert _in_space(env, agent, action), agent
            assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in action.values())
    assert all(report["ok"] for step in trace.status for report in step.values())


def test_a_small_message_size_is_rejected_at_reset_with_the_size_to_use():
    env = _env(message_size=8)
    env.reset(seed=0)
    policy = SwarmControlPolicy(scenario=env.scenario)
    with pytest.raises(ValueError, match=r"message_size=34"):
        policy.reset("S1", controllers.spec_for(env, "S1"))


def test_the_scenario_option_is_required():
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"scenario=env\.scenario"):
        SwarmControlPolicy().reset("S1", controllers.spec_for(env, "S1"))


def test_inputs_built_from_the_observation_match_the_true_links():
    env = _env()
    obs, policies = _reset(env)
    for _ in range(4):
        obs, *_ = env.step({a: policies[a].act(obs[a]) for a in env.agents})
    world = env._world
    upstream = {int(p[h + 1]): set() for p in world.paths() if p for h in range(len(p) - 1)}
    for p in world.paths():
        for h in range(len(p) - 1):
            upstream[int(p[h + 1])].add(int(p[h]))
    for i, agent in enumerate(env.possible_agents):
        codec = policies[agent].codec
        inputs = codec.build(obs[agent], codec.inbox(obs[agent]), 4)
        assert inputs.channel == int(world.channel[i])
        assert {link.tx for link in inputs.in_links} == upstream.get(i, set())
        for link in inputs.in_links:
            assert link.sinr == pytest.approx(world.radio_state.sinr[link.tx, i], rel=1e-3)
            assert link.gain == pytest.approx(world.radio_state.gain[link.tx, i], rel=1e-3)
        assert inputs.tx_power_w == pytest.approx(world.tx_power_w[i], rel=1e-4)
        downstream = {int(p[h + 1]) for p in world.paths() if p for h in range(len(p) - 1) if p[h] == i}
        assert {link.rx for link in inputs.out_links} == downstream
        for link in inputs.out_links:
            assert link.sinr == pytest.approx(world.radio_state.sinr[i, link.rx], rel=1e-3)
        for j, g in inputs.neighbor_gain.items():
            assert g == pytest.approx(world.radio_state.gain[j, i], rel=1e-3)
        assert inputs.noise_w == pytest.approx(world.radio_state.noise_w, rel=1e-4)


@pytest.mark.parametrize(("scheme", "scenario"), [("swarmcontrol", "s3"), ("swarmcontrol", "s5"), ("jotp", "s3")])
def test_an_action_depends_only_on_the_observation(scheme, scenario):
    env = _env(scenario, message_size=44)
    obs, _ = env.reset(seed=0)
    policies = controllers.make_policies(scheme, env, scenario=env.scenario)
    for agent, policy in policies.items():
        policy.reset(agent, controllers.spec_for(env, agent))
    for _ in range(5):
        obs, *_ = env.step({a: policies[a].act(obs[a]) for a in env.agents})
    agent = "R1"  # a relay: on s5 it flies (motion layer), on s3 it routes
    twin = copy.deepcopy(policies[agent])
    expected = twin.act(obs[agent])
    world = env._world
    others = [i for i, a in enumerate(env.possible_agents) if a != agent]
    world.positions_m[others] += 3.0
    world.tx_power_dbm[others] = -20.0
    world.tx_power_w[others] = 1e-5
    world.queues_bits[:, others] = 1e5
    world.source_rate_bps[:] = 1e3
    world.radio_state = None  # nothing of the true radio state may be read either
    got = policies[agent].act(obs[agent])
    for key, value in expected.items():
        assert np.array_equal(np.asarray(got[key]), np.asarray(value)), key


def test_s3_delivered_throughput_beside_best_response_and_no_control():
    """Reported, not ranked: mean network throughput over the last 20 of 60 periods, seed 0."""
    results = {}
    routed = Directive(objective="max_log_rate", layers=("physical", "transport", "network"))
    for label, scheme in (("swarmcontrol", "swarmcontrol"), ("swarmcontrol+network", "swarmcontrol"),
                          ("jotp", "jotp"), ("best_response", "best_response"), ("no_control", "no_control")):
        env = _env(periods=60)
        options = {"scenario": env.scenario} if scheme in ("swarmcontrol", "jotp") else {}
        if label == "swarmcontrol+network":
            options["directive"] = routed
        trace = controllers.run_episode(env, controllers.make_policies(scheme, env, **options), seed=0)
        results[label] = float(trace.network_throughput_bps()[-20:].mean())
    print("s3 network throughput, last 20 of 60 periods (kbit/s): "
          + ", ".join(f"{k}={v / 1e3:.1f}" for k, v in results.items()))
    assert results["swarmcontrol"] > 0.0 and results["swarmcontrol+network"] > 0.0
    assert results["jotp"] > 0.0


def test_lost_and_late_messages_keep_actions_valid():
    env = swarm_env.parallel_env("s3", physics="kinematic", max_periods=30, message_size=MESSAGE_SIZE,
                                 message_loss=0.3, message_delay_steps=2)
    directive = Directive(objective="max_log_rate", layers=("physical", "transport", "network"))
    trace = controllers.run_episode(
        env, controllers.make_policies("swarmcontrol", env, directive=directive, scenario=env.scenario), seed=4)
    for actions in trace.actions:
        for agent, action in actions.items():
            assert _in_space(env, agent, action), agent
    assert all(path is not None for path in trace.snapshots[-1].paths)
    assert all(report["ok"] for step in trace.status for report in step.values())


def test_a_solver_failure_keeps_the_last_power_and_is_reported(monkeypatch):
    env = _env()
    obs, policies = _reset(env)
    for _ in range(5):
        actions = {a: policies[a].act(obs[a]) for a in env.agents}
        obs, *_ = env.step(actions)
    agent = "S1"
    policy = policies[agent]
    last = actions[agent]

    def broken(inputs):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(policy.solver, "step", broken)
    action = policy.act(obs[agent])
    assert action["tx_power_dbm"][0] == last["tx_power_dbm"][0]
    assert np.array_equal(action["source_rate_bps"], last["source_rate_bps"])
    assert np.array_equal(action["message"], last["message"])
    assert _in_space(env, agent, action)
    report = policy.status()
    assert report["ok"] is False and "solver crashed" in report["status"]
    monkeypatch.undo()
    policy.act(obs[agent])
    assert policy.status()["ok"] is True


def test_set_directive_reprograms_live_from_the_current_power():
    env = _env()
    obs, policies = _reset(env)
    for _ in range(8):
        obs, *_ = env.step({a: policies[a].act(obs[a]) for a in env.agents})
    agent = "S1"
    policy = policies[agent]
    prices = dict(policy.solver.lam)
    power = float(obs[agent]["L1_physical"]["tx_power_dbm"][0])
    policy.set_directive(Directive(objective="max_log_rate", layers=("physical", "transport", "network")))
    assert policy.directive.optimizes("network") and policy.solver.lam == prices
    assert "reprogrammed" in policy.status()["status"]
    action = policy.act(obs[agent])
    assert abs(float(action["tx_power_dbm"][0]) - power) <= 0.5 + 1e-3  # one relaxed step from the current power
    assert _in_space(env, agent, action)


def test_the_wire_format_round_trips_the_interference_prices():
    env = _env()
    env.reset(seed=0)
    policy = SwarmControlPolicy(scenario=env.scenario)
    policy.reset("R3", controllers.spec_for(env, "R3"))
    codec: ObservationCodec = policy.codec
    lay = codec.layout
    msg = lay.empty()
    msg[lay.received] = 3e-14
    slots = lay.slots(msg)
    slots[0] = (2, 1, 1e-5, 3.0, 3.0 / 5e-14, 0.0, 0.0)
    msg[lay.slots_start:lay.size] = slots.ravel()
    wire = codec.encode(msg, {0: 6}, {0: 2e4})
    assert np.all(np.abs(wire) <= 1e6) and wire.shape == (MESSAGE_SIZE,)
    back = codec.decode(wire.astype(float))
    assert lay.slots(back)[0, 4] == pytest.approx(3.0 / 5e-14, rel=1e-5)
    assert back[lay.received][0] == pytest.approx(3e-14, rel=1e-5)
    hops, rates = codec.trailer_of(back)
    assert hops.tolist() == [6, -1] and rates[0] == pytest.approx(2e4)


def _hop_counts(reach: np.ndarray, destination: int) -> np.ndarray:
    """BFS hop count of every node to ``destination`` over the radio-range graph (−1 unreachable)."""
    counts = np.full(len(reach), -1)
    counts[destination] = 0
    frontier = [destination]
    while frontier:
        nxt = []
        for k in frontier:
            for i in np.flatnonzero(reach[:, k]):
                if counts[i] < 0:
                    counts[i] = counts[k] + 1
                    nxt.append(int(i))
        frontier = nxt
    return counts


def test_price_based_routing_switches_only_to_closer_neighbors_with_hysteresis():
    from swarm_env.radio.range import in_radio_range
    from swarm_env.units import dbm_to_w

    env = _env(periods=40)
    directive = Directive(objective="max_log_rate", layers=("physical", "transport", "network"))
    policies = controllers.make_policies("swarmcontrol", env, directive=directive, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=0)
    first = trace.snapshots[0]
    reach = in_radio_range(first.gain, dbm_to_w(env.scenario.power_limits_dbm()[1]), first.noise_w)
    _, destinations = env.scenario.session_endpoints()
    switches: dict[tuple[int, int], list[int]] = {}
    previous = first.routes
    for t, snap in enumerate(trace.snapshots):
        assert all(path is not None for path in snap.paths)  # loop-free, never broken
        for s, i in zip(*np.nonzero(snap.routes != previous), strict=True):
            new = int(snap.routes[s, i])
            hops = _hop_counts(reach, int(destinations[s]))  # computed here from the true gains
            assert reach[i, new], (t, s, i, new)  # a neighbor it hears
            assert 0 <= hops[new] < hops[i], (t, s, i, new)  # one hop closer: no loops
            switches.setdefault((int(s), int(i)), []).append(t)
        previous = snap.routes
    assert switches  # it does re-route on s3
    for times in switches.values():
        assert np.all(np.diff(times) >= 5)
    distances = policies["D1"].codec.distance_of(policies["D1"].codec.decode(trace.actions[-1]["D1"]["message"]))
    assert distances[0] == 0.0


def test_motion_moves_free_relays_within_limits_and_never_moves_held_nodes():
    env = _env("s5", periods=25, message_size=44)
    directive = Directive(objective="max_log_rate", layers=("physical", "network", "transport", "motion"))
    policies = controllers.make_policies("swarmcontrol", env, directive=directive, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=0)
    fixed = np.array([not node.movable for node in env.scenario.nodes])
    positions = np.array([s.positions_m for s in trace.snapshots])
    assert np.allclose(positions[:, fixed], positions[0, fixed])
    assert np.abs(positions[-1, ~fixed] - positions[0, ~fixed]).max() > 0.5  # free relays do move
    lo, hi = np.asarray(env.scenario.bounds.min_m), np.asarray(env.scenario.bounds.max_m)
    for actions in trace.actions:
        for agent, action in actions.items():
            assert _in_space(env, agent, action)
            i = env.possible_agents.index(agent)
            if action["motion_mode"] == 2:
                assert not fixed[i]
                target = np.asarray(action["position_m"])
                assert np.all(target >= lo + 1.0 - 1e-4) and np.all(target <= hi - 1.0 + 1e-4)
    for t, actions in enumerate(trace.actions[1:], start=1):
        for agent, action in actions.items():
            if action["motion_mode"] == 2:
                i = env.possible_agents.index(agent)
                step = np.linalg.norm(action["position_m"] - trace.snapshots[t - 1].positions_m[i])
                assert step <= env.scenario.flight.max_speed_mps * env.scenario.control_period_s + 1e-3


def test_routes_re_form_around_a_failed_relay_and_every_session_delivers_again():
    env = _env(periods=60)
    failed = {}

    def fail_the_relay_of_session_one(step, env, policies):
        relay = env.snapshot().paths[0][1]
        failed["index"] = relay
        env.fail_node(env.scenario.node_ids[relay])

    policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario)
    trace = controllers.run_episode(env, policies, seed=1, events={30: fail_the_relay_of_session_one})
    throughput = trace.throughput_bps()
    # the failure does hit: a session routed through the relay when it fails loses more than half its
    # throughput. (Not necessarily session 1: with losers attempting under random access, SwarmControl
    # moves session 1 onto session 2's relay R1 at period 25 and, from what it saw at period 29, back
    # off it at period 30 itself, so the failure of R1 breaks session 2's route.)
    through = [s for s, p in enumerate(trace.snapshots[29].paths) if p and failed["index"] in p]
    assert 0 in through
    assert any(throughput[31:33, s].max() < 0.5 * throughput[20:30, s].mean() for s in through)
    repaired = [t for t in range(30, 60) if all(p is not None and failed["index"] not in p
                                                 for p in trace.snapshots[t].paths)]
    assert repaired and repaired[0] <= 45  # routes around it within 15 periods
    assert np.all(throughput[-10:].mean(axis=0) > 10e3)  # both sessions deliver again


def test_mean_interference_mode_weights_neighbors_by_airtime_and_removes_the_own_share():
    """The min_power programs' SINR: the others' mean power at the receiver (hand-worked numbers)."""
    from decomposition.solvers.base import MessageLayout

    env = _env()
    env.reset(seed=0)
    spec = controllers.spec_for(env, "S1")
    layout = MessageLayout(spec.num_sessions, spec.channel.num_channels)
    codec = ObservationCodec(spec, layout, interference="mean")
    rb = spec.channel.raw_bit_rate_bps
    msg = np.zeros(codec.required_message_size)
    trailer = layout.size
    msg[trailer:trailer + 2] = (4, -1)  # next hops
    msg[trailer + 2:trailer + 4] = (0.25 * rb, 0.5 * rb)  # carried rates: airtime 0.75
    assert codec.airtime_of(msg) == pytest.approx(0.75)
    msg[trailer + 2:trailer + 4] = (rb, rb)
    assert codec.airtime_of(msg) == 1.0  # capped
    # receiver 2 announces 5e-12 W on sub-channel 0, of which this node's own share (gain 1e-9,
    # 1 mW, airtime 0.2) is 2e-13 W: the link's SINR is 1e-12 / (5e-12 − 2e-13)
    msg[layout.received] = (5e-12, 1e-13, 1e-13)
    codec.sent_power_w = [1e-3, 1e-3]
    sinr = codec._out_sinr(2, 1e-9, 1e-3, 0.2, 0, {2: msg}, measured=0.01)
    assert sinr == pytest.approx(1e-12 / (5e-12 - 2e-13))
    assert ObservationCodec(spec, layout)._out_sinr(2, 1e-9, 1e-3, 0.2, 0, {2: msg}, measured=0.01) == 0.01
    with pytest.raises(ValueError, match="interference"):
        ObservationCodec(spec, layout, interference="average")


def test_min_power_programs_see_the_all_on_sinr_in_the_fdm_world():
    """Under random access an SINR-target program sees the airtime-weighted interference; with the
    paper's FDM MAC every radio with traffic is on the air, so it sees the all-on SINR."""
    from controllers.swarmcontrol import SwarmControlPolicy
    from decomposition.directive import Directive

    modes = {}
    for name in ("s3", "s3_fdm"):
        env = swarm_env.parallel_env(name, physics="kinematic", max_periods=3, message_size=34)
        policies = controllers.make_policies("swarmcontrol", env, scenario=env.scenario,
                                             directive=Directive(objective="min_power",
                                                                 layers=("physical", "network"),
                                                                 constraints={"min_sinr_db": 10.0}))
        env.reset(seed=0)
        policy = policies["S1"]
        assert isinstance(policy, SwarmControlPolicy)
        policy.reset("S1", controllers.spec_for(env, "S1"))
        modes[name] = policy.codec.interference
        env.close()
    assert modes == {"s3": "mean", "s3_fdm": "all_on"}
