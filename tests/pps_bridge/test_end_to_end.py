"""End to end: 8 emulated vehicles + 8 PPS nodes + the radio medium, separate processes on loopback.

The process runs are slow (17 processes start on a 2-core machine: ≈ 45 CPU seconds of imports), so
the default tests fly the same parts as threads of one process (`run_swarm_threads`): best_response in
real time, SwarmControl in lockstep. Slow: best_response on s5 for 15 control periods, SwarmControl for
30 in lockstep and in real time, best_response for 30 with 30 % peer packet loss, an RL policy cloned
from SwarmControl for 30. Each compares the network throughput the bridge ends at (mean of the last
5 periods) with the pure simulation of the same scenario, controller and seed
(`controllers.run_episode` on the kinematic backend).

Lockstep (`SwarmLaunch.lockstep`): the emulators' clocks are driven by their nodes, each period is
flown one physics step of the simulation at a time, with the on-board barrier fed by per-step beacons,
so the bridge flies the simulation's trajectory (positions within 1e-4 m, throughput equal period by
period). In real time SwarmControl's end state on s5 is not reproducible at the 10 % level: the pure
simulation itself, with the free relays' start moved by 5 mm (sigma), leaves its trajectory at period
26 in 2 of 6 draws (`python -m pps_bridge.sensitivity`) and ends at 109.2 instead of 123.9 kbit/s; a
real-time flight's timing moves the relays by centimetres (measured below).
"""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from pps_bridge.compare import pure_simulation, simulate, tail_mean
from pps_bridge.swarm import SwarmLaunch, run_swarm, run_swarm_threads


def _fly_and_compare(controller: str, periods: int, runner=run_swarm, **launch):
    result = runner(SwarmLaunch("s5", controller, periods, seed=0, speed=4.0, timeout_s=400.0, **launch))
    bridge = np.array([p["network_throughput_bps"] for p in result["periods"]])
    sim = pure_simulation("s5", controller, 0, periods)
    b, s = tail_mean(bridge), tail_mean(sim)
    mode = "lockstep" if launch.get("lockstep") else "real time"
    print(f"\n{controller} on s5, {periods} periods ({mode}): bridge ends at {b / 1e3:.1f} kbit/s, "
          f"pure simulation at {s / 1e3:.1f} kbit/s ({100 * (b - s) / s:+.1f} %)")
    return result, bridge, b, s


def _simulated_positions(controller: str, periods: int) -> np.ndarray:
    return np.array([snap.positions_m for snap in simulate("s5", controller, 0, periods).snapshots])


def _check_lockstep(result, bridge, controller: str, periods: int) -> None:
    """The simulation's trajectory: every period's throughput and positions, every step flown."""
    np.testing.assert_allclose(bridge, pure_simulation("s5", controller, 0, periods), rtol=1e-3)
    flown = np.array([p["positions_m"] for p in result["periods"]])
    err = float(np.abs(flown - _simulated_positions(controller, periods)).max())
    print(f"largest position difference from the simulation over {periods} periods: {err * 1e3:.4f} mm")
    assert err < 1e-4  # float32 telemetry and beacons (measured: < 0.01 mm)
    for status in result["nodes"].values():
        assert status["lockstep"]["beacon_misses"] == 0 and status["lockstep"]["clock_jumps"] == 0
        assert status["deadline_misses"] == 0 and status["late_messages"] == 0


def _check_flight(result, relays_move: bool = True):
    sc = swarm_env.scenarios.get("s5")
    start = np.asarray(sc.initial_positions_m())
    first = np.array(result["periods"][0]["positions_m"])
    last = np.array(result["periods"][-1]["positions_m"])
    # every vehicle took off from the ground (the emulators start at z = 0) to its scenario altitude
    np.testing.assert_allclose(first[:, 2], start[:, 2], atol=0.3)
    free = [i for i, nd in enumerate(sc.nodes) if nd.movable]
    held = [i for i, nd in enumerate(sc.nodes) if not nd.movable]
    if relays_move:  # (JOTP controls transport and power only: its relays hold)
        assert max(np.linalg.norm(last[free] - start[free], axis=1)) > 0.5, "no free relay moved"
    assert max(np.linalg.norm(last[held] - start[held], axis=1)) < 0.3, "a hold-mode node drifted"
    nodes = result["nodes"]
    assert len(nodes) == sc.num_nodes
    for status in nodes.values():
        assert status["periods"] >= len(result["periods"]) and status["decision_failures"] == 0
        assert status["peer"]["forged"] == status["peer"]["replayed"] == status["peer"]["malformed"] == 0
        assert status["final_mode"] == "LAND"  # clean shutdown lands


def test_swarm_in_threads_matches_pure_simulation():
    """The quick default version: the same 17 parts as threads of this process (MAVLink 2, peer and
    medium traffic still on loopback UDP)."""
    result, _, b, s = _fly_and_compare("best_response", 15, runner=run_swarm_threads)
    _check_flight(result)
    assert abs(b - s) <= 0.10 * s


@pytest.mark.slow
def test_best_response_swarm_matches_pure_simulation():
    result, _, b, s = _fly_and_compare("best_response", 15)
    _check_flight(result)
    assert abs(b - s) <= 0.10 * s
    for status in result["nodes"].values():
        assert status["failsafe_events"] == []


def test_swarmcontrol_in_threads_in_lockstep_flies_the_simulation():
    """The quick default version of the SwarmControl run: lockstep, the parts as threads."""
    result, bridge, b, s = _fly_and_compare("swarmcontrol", 30, runner=run_swarm_threads, lockstep=True)
    _check_flight(result)
    _check_lockstep(result, bridge, "swarmcontrol", 30)
    assert abs(b - s) <= 0.10 * s


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["swarmcontrol", "best_response", "jotp"])
def test_swarm_in_lockstep_matches_pure_simulation(controller):
    """17 processes, lockstep: the end figure within 10 % (measured: equal for all three), every
    period's throughput within 0.1 % and the positions within 0.1 mm of the simulation's."""
    result, bridge, b, s = _fly_and_compare(controller, 30, lockstep=True)
    _check_flight(result, relays_move=controller != "jotp")
    _check_lockstep(result, bridge, controller, 30)
    if controller == "swarmcontrol":
        separation = [result["nodes"][k]["separation"] for k in sorted(result["nodes"], key=int)]
        assert sum(sep["updates"] for sep in separation if sep) > 0  # the barrier bound on some steps
    assert abs(b - s) <= 0.10 * s


@pytest.mark.slow
def test_swarmcontrol_swarm_in_real_time_follows_the_simulation_until_the_barrier_binds():
    """SwarmControl in real time (the emulated flight 4x wall time): every round decided with its
    round's peer messages, the on-board separation filter engaged (position beacons, filtered
    setpoints) and the first 12 periods equal to the simulation's. The end figure is printed, not
    asserted (see the module docstring; measured -11.9 %: the 109.2 kbit/s end state)."""
    result, bridge, _, _ = _fly_and_compare("swarmcontrol", 30)
    _check_flight(result)
    for status in result["nodes"].values():  # synchronous rounds: every decision had its round's messages
        assert status["deadline_misses"] == 0 and status["late_messages"] == 0
    sc = swarm_env.scenarios.get("s5")
    separation = [result["nodes"][k]["separation"] for k in sorted(result["nodes"], key=int)]
    for i, nd in enumerate(sc.nodes):  # every relay heard its neighbors' beacons; the barrier bound somewhere
        if nd.movable:
            assert separation[i]["beacons_received"] > 0
    assert sum(sep["updates"] for sep in separation if sep) > 0
    # before the vehicles come within the separation barrier the runs match period by period
    np.testing.assert_allclose(bridge[:12], pure_simulation("s5", "swarmcontrol", 0, 12), rtol=0.02)


@pytest.mark.slow
def test_best_response_swarm_converges_with_30_percent_peer_loss():
    """Best response floods its routing distance vector in the messages; with 30 % of the peer
    packets dropped every session must still be routed and delivering, near the lossless run."""
    result, _, b, s = _fly_and_compare("best_response", 30, peer_loss=0.3)
    _check_flight(result)
    lost = [st["peer"]["lost_injected"] / max(1, st["peer"]["lost_injected"] + st["peer"]["sent"])
            for st in result["nodes"].values()]
    assert 0.2 < float(np.mean(lost)) < 0.4
    per_session = np.array([p["session_throughput_bps"] for p in result["periods"][-5:]])
    assert (per_session > 0).all(), "a session stopped delivering"
    assert b >= 0.7 * s
    lossy = tail_mean(pure_simulation("s5", "best_response", 0, 30, message_loss=0.3))
    print(f"pure simulation with 30 % message loss ends at {lossy / 1e3:.1f} kbit/s")
    assert abs(b - lossy) <= 0.15 * lossy


@pytest.mark.slow
def test_rl_policy_flies_on_the_bridge(tmp_path):
    """An RL policy (PPO cloned from SwarmControl, `experiments.rl.bc`) runs on every node of the
    bridge with the environment's observation and action, and ends within 10 % of the pure
    simulation of the same model, scenario and seed (measured: +0.1 % over 30 periods)."""
    sb3 = pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    from controllers.rl_policy import FlatMeta, save_model
    from experiments.rl.bc import collect, fit
    from experiments.rl.envs import EnvSpec, make_vec_env

    size = 33  # what SwarmControl (the teacher) needs on s5
    spec = EnvSpec(scenario="s5", max_periods=30, message_size=size)
    vec = make_vec_env(spec, num_envs=1, num_cpus=1, seed=0)
    model = sb3.PPO("MlpPolicy", vec, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    fit(model, collect(spec, seeds=[0, 1], teacher="swarmcontrol"), epochs=60)
    vec.close()
    path = save_model(model, tmp_path / "model", FlatMeta.of(spec.make_flat(), "PPO", spec.env_options()))
    result = run_swarm(SwarmLaunch("s5", "rl", 30, seed=0, speed=2.0, timeout_s=500.0, message_size=size,
                                   policy_options={"model": str(path)}))
    bridge = np.array([p["network_throughput_bps"] for p in result["periods"]])
    sim = pure_simulation("s5", "rl", 0, 30, message_size=size, model=str(path))
    b, s = tail_mean(bridge), tail_mean(sim)
    print(f"\nrl (BC from swarmcontrol) on s5, 30 periods: bridge ends at {b / 1e3:.1f} kbit/s, "
          f"pure simulation at {s / 1e3:.1f} kbit/s ({100 * (b - s) / max(s, 1e-9):+.1f} %)")
    for status in result["nodes"].values():
        assert status["periods"] >= 30 and status["decision_failures"] == 0
        assert status["final_mode"] == "LAND"
    assert s > 0 and abs(b - s) <= 0.10 * s
