"""Learner throughput: env steps/s the SB3 learner sees with SuperSuit in-process vs worker processes.

    python -m experiments.rl.benchmark --scenario toy --num-envs 4 --cpus 1,2

For each ``num_cpus`` it builds the same vector env (``num_envs`` copies × all agents), then times

* ``sample``: the policy choosing actions and the vector env stepping (what rollouts cost), and
* ``learn``: a whole ``PPO.learn`` (rollouts + gradient updates),

and prints env steps/s (one step of one env copy, all its agents) and agent steps/s (SB3 timesteps).
On a 2-core machine 2 workers help only when the env dominates; the printout shows which it is.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

from experiments.rl.envs import EnvSpec, make_vec_env
from swarm_env.arguments import integer, integers


@dataclass(frozen=True)
class Throughput:
    num_cpus: int
    num_envs: int
    agents: int
    sample_env_steps_per_s: float
    learn_env_steps_per_s: float

    @property
    def sample_agent_steps_per_s(self) -> float:
        return self.sample_env_steps_per_s * self.agents

    @property
    def learn_agent_steps_per_s(self) -> float:
        return self.learn_env_steps_per_s * self.agents


def measure(spec: EnvSpec, num_cpus: int, num_envs: int = 4, sample_steps: int = 200, learn_timesteps: int = 4096,
            seed: int = 0) -> Throughput:
    """Time sampling and learning for one worker configuration (same seed, same model size)."""
    import stable_baselines3 as sb3

    vec = make_vec_env(spec, num_envs=num_envs, num_cpus=num_cpus, seed=seed)
    try:
        agents = vec.num_envs // num_envs
        model = sb3.PPO("MlpPolicy", vec, n_steps=64, batch_size=64 * agents, n_epochs=5, seed=seed, device="cpu")
        obs = vec.reset()
        start = time.perf_counter()
        for _ in range(sample_steps):
            action, _ = model.predict(obs, deterministic=False)
            obs, *_ = vec.step(action)
        sample_s = time.perf_counter() - start
        start = time.perf_counter()
        model.learn(learn_timesteps)
        learn_s = time.perf_counter() - start
        learn_env_steps = model.num_timesteps / agents
    finally:
        vec.close()
    return Throughput(num_cpus, num_envs, agents, sample_steps * num_envs / sample_s, learn_env_steps / learn_s)


def format_rows(rows: list[Throughput]) -> str:
    head = (f"{'workers':>8} {'envs':>5} {'agents':>6} {'sample env st/s':>16} {'sample agent st/s':>18} "
            f"{'learn env st/s':>15} {'learn agent st/s':>17}")
    lines = [head]
    for r in rows:
        workers = "in-proc" if r.num_cpus == 1 else str(r.num_cpus)
        lines.append(f"{workers:>8} {r.num_envs:>5} {r.agents:>6} {r.sample_env_steps_per_s:>16.1f} "
                     f"{r.sample_agent_steps_per_s:>18.1f} {r.learn_env_steps_per_s:>15.1f} "
                     f"{r.learn_agent_steps_per_s:>17.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.rl.benchmark", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="toy")
    p.add_argument("--physics", default="kinematic", choices=("kinematic", "pybullet"))
    p.add_argument("--num-envs", type=integer(1), default=4, help="env copies (default 4)")
    p.add_argument("--cpus", type=integers(1), default=[1, 2],
                   help="comma-separated num_cpus values (1 = in-process; default 1,2)")
    p.add_argument("--sample-steps", type=integer(1), default=200, help="vector steps timed for sampling")
    p.add_argument("--learn-timesteps", type=integer(1), default=4096, help="SB3 timesteps timed for PPO.learn")
    p.add_argument("--torch-threads", type=integer(1), default=1)
    args = p.parse_args(argv)
    cpus = args.cpus
    import torch

    torch.set_num_threads(args.torch_threads)
    spec = EnvSpec(scenario=args.scenario, physics=args.physics)
    try:
        rows = [measure(spec, c, args.num_envs, args.sample_steps, args.learn_timesteps) for c in cpus]
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"scenario {args.scenario} ({args.physics}), PPO MlpPolicy, torch threads {args.torch_threads}")
    print(format_rows(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
