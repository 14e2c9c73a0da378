"""Evaluate a trained policy beside the controllers and a random policy on the same seeds.

Every scheme runs through `controllers.run_episode` in the Dict env (the trained model as
`controllers.rl_policy.RLPolicy`), so all are measured the same way:

* ``return``: the episode return, the sum over steps of the sum over agents of their rewards
  (with the default ``reward_split="shared"`` that is the objective value summed over the episode);
* ``throughput_bps``: the network throughput (all sessions) averaged over the episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

import controllers
from controllers.base import Action, Observation, PolicySpec
from controllers.rl_policy import action_decoder
from experiments.rl.envs import NEEDS_SCENARIO, EnvSpec

BASELINES = ("random", "no_control", "best_response", "swarmcontrol", "jotp")


class RandomFlatPolicy:
    """Uniform actions in the flat ``Box(-1, 1)``, decoded like the learner's: the RL floor."""

    scheme = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)

    def reset(self, agent: str, spec: PolicySpec) -> None:
        self.agent = agent
        self._decoder = action_decoder(spec)
        self._rng = np.random.default_rng([self.seed, spec.index])
        self._dim = self._decoder.action_space(agent).shape[0]

    def act(self, observation: Observation) -> Action:
        return self._decoder.decode_action(self.agent, self._rng.uniform(-1.0, 1.0, self._dim))


@dataclass(frozen=True)
class SchemeResult:
    """One scheme's episodes on the evaluation seeds."""

    scheme: str
    seeds: tuple[int, ...]
    returns: tuple[float, ...]
    throughput_bps: tuple[float, ...]

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))

    @property
    def mean_throughput_bps(self) -> float:
        return float(np.mean(self.throughput_bps))

    def to_dict(self) -> dict[str, Any]:
        raw = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        return {**raw, "mean_return": self.mean_return, "mean_throughput_bps": self.mean_throughput_bps}


def policies_for(scheme: str, env: Any, seed: int, model: Any = None) -> dict[str, Any]:
    """One policy per agent for ``scheme`` (``"rl"`` needs ``model``: a path or an `RLPolicy` argument)."""
    if scheme == "random":
        return {a: RandomFlatPolicy(seed=seed) for a in env.possible_agents}
    if scheme == "rl":
        if model is None:
            raise ValueError("model: got None; allowed: a model zip path (or (model, meta)) for scheme 'rl'")
        if isinstance(model, tuple):
            return {a: controllers.rl_policy.RLPolicy(model[0], meta=model[1]) for a in env.possible_agents}
        return controllers.make_policies("rl", env, model=model)
    if scheme in NEEDS_SCENARIO:
        return controllers.make_policies(scheme, env, scenario=env.scenario)
    return controllers.make_policies(scheme, env)


def evaluate(env_spec: EnvSpec, schemes: Sequence[str], seeds: Sequence[int], model: Any = None,
             progress: bool = False) -> dict[str, SchemeResult]:
    """Run every scheme on every seed; ``"rl"`` among ``schemes`` uses ``model``."""
    allowed = (*BASELINES, "rl")
    unknown = [s for s in schemes if s not in allowed]
    if unknown:
        raise ValueError(f"schemes: got {unknown}; allowed: {', '.join(allowed)}")
    out: dict[str, SchemeResult] = {}
    bar = tqdm(total=len(schemes) * len(seeds), desc="evaluate", unit="ep", disable=not progress, leave=False)
    for scheme in schemes:
        returns, throughput = [], []
        for seed in seeds:
            bar.set_postfix_str(scheme)
            env = env_spec.make()
            try:
                trace = controllers.run_episode(env, policies_for(scheme, env, seed, model), seed=int(seed))
            finally:
                env.close()
            returns.append(float(sum(sum(r.values()) for r in trace.rewards)))
            throughput.append(float(trace.network_throughput_bps().mean()))
            bar.update(1)
        out[scheme] = SchemeResult(scheme, tuple(int(s) for s in seeds), tuple(returns), tuple(throughput))
    bar.close()
    return out


def format_table(results: Mapping[str, SchemeResult]) -> str:
    """A plain-text table: scheme, mean return, mean throughput (kbit/s), per-seed returns."""
    lines = [f"{'scheme':<14} {'mean return':>12} {'thr kbit/s':>11}  returns per seed"]
    for name, res in results.items():
        per_seed = ", ".join(f"{r:.1f}" for r in res.returns)
        lines.append(f"{name:<14} {res.mean_return:>12.2f} {res.mean_throughput_bps / 1e3:>11.2f}  {per_seed}")
    return "\n".join(lines)
