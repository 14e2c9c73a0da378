"""Step many worlds at once with the batched env, and check one of them against the single env.

    python examples/batched_worlds.py --scenario s3_fdm --worlds 256 --periods 10

Every agent of every world takes a random action inside its mask: random power, rate and velocity
steps, and a random allowed next hop. Each period prints the mean network throughput over the
worlds. At the end it prints the env steps per second. It also replays world 0's actions in a single
`swarm_env.rl_env`, and prints the largest difference between that env's observations and world 0's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import swarm_env


def random_masked_actions(rng: np.random.Generator, mask: np.ndarray, nvec: np.ndarray, continuous_size: int
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(B, N, C) continuous and (B, N, D) discrete actions: each next hop uniform among the allowed."""
    b, n, s, _ = mask.shape
    keys = np.where(mask > 0, rng.random(mask.shape), -1.0)
    hops = keys.argmax(axis=-1)  # (B, N, S)
    rest = [rng.integers(0, int(k), (b, n, 1)) for k in nvec[s:]]
    discrete = np.concatenate([hops, *rest], axis=-1)
    continuous = rng.uniform(-1.0, 1.0, (b, n, continuous_size)) * (rng.random((b, n, continuous_size)) < 0.3)
    return continuous, discrete


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s3_fdm")
    parser.add_argument("--worlds", type=int, default=256)
    parser.add_argument("--periods", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = swarm_env.batched_env(args.scenario, num_worlds=args.worlds, max_cycles=args.periods)
    single = swarm_env.rl_env(args.scenario, max_cycles=args.periods)
    env.reset(seed=args.seed)
    one, _ = single.reset(seed=args.seed)  # world 0 starts with the same seed
    lay = env.layout
    nvec = np.array(lay.discrete_nvec)
    rng = np.random.default_rng(args.seed)
    agents = env.possible_agents
    largest = 0.0
    wall = 0.0
    for period in range(args.periods):
        blocks = env.observation_arrays()
        continuous, discrete = random_masked_actions(rng, blocks["action_mask"], nvec, lay.continuous_size)
        start = time.perf_counter()
        _, _, _, _, infos = env.step_arrays(continuous, discrete)
        wall += time.perf_counter() - start
        actions = {a: {"continuous": continuous[0, i].astype(np.float32), "discrete": discrete[0, i]}
                   for i, a in enumerate(agents)}
        one, *_ = single.step(actions)
        # after the last period world 0 has already started its next episode: compare its final observation
        ours = infos["final_observation"] if infos["episode_done"][0] else env.observation_arrays()
        for i, a in enumerate(agents):
            row = ours[a]["observation"][0] if infos["episode_done"][0] else ours["observation"][0, i]
            largest = max(largest, float(np.max(np.abs(row - one[a]["observation"]))))
        total = infos["session_throughput_bps"].sum(axis=1)
        print(f"period {period + 1:3d}: mean network throughput over {args.worlds} worlds "
              f"{total.mean() / 1e3:8.2f} kbit/s")
    print(f"{args.worlds} worlds of {args.scenario}: {args.worlds * args.periods / wall:.0f} env steps/s")
    print(f"world 0 against the single env: largest observation difference {largest:.2e}")


if __name__ == "__main__":
    main()
