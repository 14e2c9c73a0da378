"""A scenario of your own in YAML: two rooftop cameras stream to a ground station through two drones.

    python examples/custom_scenario.py --periods 20

Fields left out (channel, flight limits, network parameters) take the defaults; `Scenario.save` writes
every field, `swarm_env.scenarios.register(name, path)` makes the file a named scenario.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import controllers
import swarm_env
from swarm_env.arguments import integer  # a bad value: one usage line, exit 2
from swarm_env.scenario import Scenario

ROOFTOP_YAML = """
name: rooftop
description: two rooftop cameras stream video to a ground station through two relay drones
bounds: {min_m: [0, 0, 0], max_m: [30, 20, 10]}
nodes:
  - {id: cam1, role: source, position_m: [2, 5, 3], hold: true}
  - {id: cam2, role: source, position_m: [2, 15, 3], hold: true}
  - {id: uav1, role: relay, position_m: [12, 8, 4]}
  - {id: uav2, role: relay, position_m: [12, 12, 4]}
  - {id: gcs, role: destination, position_m: [24, 10, 1], hold: true}
sessions:
  - {id: video1, source: cam1, destination: gcs}
  - {id: video2, source: cam2, destination: gcs}
"""


def policies_for(controller: str, env: object) -> dict:
    """One policy per agent; SwarmControl and JOTP compile their node programs from the scenario."""
    options = {"scenario": env.scenario} if controller in ("swarmcontrol", "jotp") else {}
    return controllers.make_policies(controller, env, **options)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=integer(1), default=30)
    parser.add_argument("--controller", default="best_response", choices=controllers.policy_names())
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rooftop.yaml"
        path.write_text(ROOFTOP_YAML)
        swarm_env.scenarios.register("rooftop", path, overwrite=True)
    scenario = swarm_env.scenarios.get("rooftop")
    print(f"{scenario.name}: {scenario.num_nodes} nodes, {len(scenario.sessions)} sessions — {scenario.description}")
    assert Scenario.from_yaml(scenario.to_yaml()) == scenario  # the full YAML round-trips

    env = swarm_env.parallel_env(scenario, physics="kinematic", max_periods=args.periods, message_size=64)
    trace = controllers.run_episode(env, policies_for(args.controller, env), seed=0)
    env.close()
    final = trace.snapshots[-1]
    for session, bps in zip(scenario.sessions, final.session_throughput_bps, strict=True):
        print(f"{session.id}: {bps / 1e3:.1f} kbit/s at the end")
    for node, position in zip(scenario.node_ids, final.positions_m, strict=True):
        print(f"{node:>5} at ({position[0]:5.1f}, {position[1]:5.1f}, {position[2]:4.1f}) m")


if __name__ == "__main__":
    main()
