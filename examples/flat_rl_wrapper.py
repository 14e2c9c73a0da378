"""The flat view for RL libraries: every agent gets one Box(-1, 1) observation and action vector.

    python examples/flat_rl_wrapper.py --periods 5

`FlatParallelEnv` flattens and normalizes the Dict observation and decodes a flat action field by
field (argmax for modes and next hops, affine for setpoints and power, log-uniform for rates), so
SB3/RLlib policies can act on the environment; `encode_action` is the inverse map.
"""

from __future__ import annotations

import argparse

import numpy as np

import swarm_env
from swarm_env.arguments import integer  # a bad value: one usage line, exit 2
from swarm_env.wrappers import FlatParallelEnv


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s3")
    parser.add_argument("--periods", type=integer(1), default=10)
    args = parser.parse_args(argv)

    env = FlatParallelEnv(swarm_env.parallel_env(args.scenario, physics="kinematic", max_periods=args.periods))
    observations, _ = env.reset(seed=0)
    agent = env.possible_agents[0]
    print(f"{len(env.possible_agents)} agents; observation {env.observation_space(agent)}, "
          f"action {env.action_space(agent)}")
    rng = np.random.default_rng(0)
    total = 0.0
    while env.agents:
        actions = {a: rng.uniform(-1.0, 1.0, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        observations, rewards, _, _, _ = env.step(actions)
        assert all(np.all(np.abs(o) <= 1.0) for o in observations.values())  # normalized
        total += sum(rewards.values())
    print(f"random flat actions for {args.periods} periods: summed reward {total:.3f}")
    env.close()


if __name__ == "__main__":
    main()
