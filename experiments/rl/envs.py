"""The environments RL trains in: the flat view, seeded episode after episode, and SuperSuit vector envs.

Parameter sharing: every agent of every env copy is one row of the learner's batch. SuperSuit's
``pettingzoo_env_to_vec_env_v1`` turns one `FlatParallelEnv` into a vector env with one row per agent
and ``concat_vec_envs_v1`` stacks ``num_envs`` copies, in this process (``num_cpus=1``) or in worker
processes (``num_cpus=2``). Two thin fixes on top of SuperSuit (no own vectorization):

* `SeededVecEnv`: SuperSuit 3.11's SB3 wrapper inherits ``VecEnv.seed``, which forwards to
  ``ConcatVecEnv.seed`` — a method SuperSuit no longer has, so ``PPO(..., seed=...)`` raises
  ``AttributeError``. This wrapper keeps the seed and hands it to the next ``reset``.
* `SeededFlatEnv`: SuperSuit auto-resets finished episodes with ``seed=None``, which gives the env
  fresh OS entropy; this view derives episode k's seed from the first seed instead, so a whole
  training run is reproducible.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import swarm_env
from swarm_env.wrappers import FlatParallelEnv

DEFAULT_MESSAGE_SIZE = 32  # enough for SwarmControl's messages on the paper's scenarios and the toy (26–28)
PHYSICS = ("kinematic", "pybullet")


@dataclass(frozen=True)
class EnvSpec:
    """Which env to build: scenario, objective, flight backend, episode length and other env options."""

    scenario: str = "toy"
    objective: str = "max_log_rate"
    physics: str = "kinematic"
    max_periods: int = 60
    message_size: int = DEFAULT_MESSAGE_SIZE
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.physics not in PHYSICS:
            raise ValueError(f"physics: got {self.physics!r}; allowed: {', '.join(PHYSICS)}")
        if not isinstance(self.max_periods, int) or self.max_periods < 1:
            raise ValueError(f"max_periods: got {self.max_periods!r}; allowed: an integer >= 1")

    def env_options(self) -> dict[str, Any]:
        """The keyword options of ``swarm_env.parallel_env`` (besides scenario and physics)."""
        return {"objective": self.objective, "max_periods": self.max_periods, "message_size": self.message_size,
                **self.options}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def make(self) -> Any:
        """The Dict-space `SwarmParallelEnv` (what the controllers run in)."""
        return swarm_env.parallel_env(self.scenario, physics=self.physics, **self.env_options())

    def make_flat(self, seed: int | None = None) -> SeededFlatEnv:
        """The flat view, seeding episode k from ``seed`` (see `SeededFlatEnv`)."""
        return SeededFlatEnv(self.make(), seed)


NEEDS_SCENARIO = ("swarmcontrol", "jotp")  # the schemes built with the env's scenario (they compile a directive)
SIZE_ERROR = re.compile(r"message_size: got \d+; allowed: >= (\d+)")


def teacher_message_size(scenario: str, physics: str = "kinematic", schemes: tuple[str, ...] = ("swarmcontrol", "jotp"),
                         floor: int = DEFAULT_MESSAGE_SIZE) -> int:
    """The message size to train with: at least ``floor`` and what each of ``schemes`` asks for at reset.

    SwarmControl and JOTP check the env's message size when they reset and raise naming the size
    they need (``message_size: got G; allowed: >= N``); the RL env must be as large so that they can
    run as teacher and as baselines in the very same env the model is trained in.
    """
    import controllers

    need = int(floor)
    env = swarm_env.parallel_env(scenario, physics=physics, message_size=0)
    try:
        agent = env.possible_agents[0]
        spec = controllers.spec_for(env, agent)
        for scheme in schemes:
            try:
                options = {"scenario": env.scenario} if scheme in NEEDS_SCENARIO else {}
                controllers.make_policies(scheme, env, **options)[agent].reset(agent, spec)
            except ValueError as err:
                match = SIZE_ERROR.search(str(err))
                if match is None:
                    raise
                need = max(need, int(match.group(1)))
    finally:
        env.close()
    return need


def episode_seed(first_seed: int, episode: int) -> int:
    """Episode ``episode``'s seed of a stream that started at ``first_seed`` (episode 0 is the seed itself)."""
    if episode == 0:
        return int(first_seed)
    return int(np.random.SeedSequence([int(first_seed), int(episode)]).generate_state(1)[0])


class SeededFlatEnv(FlatParallelEnv):
    """`FlatParallelEnv` whose ``reset(seed=None)`` continues a seeded stream instead of OS entropy."""

    def __init__(self, env: Any, seed: int | None = None) -> None:
        super().__init__(env)
        self._first_seed = seed
        self._episode = 0

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self._first_seed, self._episode = int(seed), 0
        if self._first_seed is None:
            return super().reset(seed=None, options=options)
        this = episode_seed(self._first_seed, self._episode)
        self._episode += 1
        return super().reset(seed=this, options=options)


def make_vec_env(spec: EnvSpec, num_envs: int = 2, num_cpus: int = 1, seed: int = 0) -> Any:
    """An SB3 ``VecEnv`` over ``num_envs`` copies × all agents, stepped in ``num_cpus`` processes.

    ``num_cpus=1`` steps the copies in this process; ``num_cpus >= 2`` in that many SuperSuit workers
    (shared-memory pipes). In-process, copy i starts its episode stream at ``seed + i``; with workers
    SuperSuit gives worker w ``seed + w`` and its j-th copy ``seed + w + j``.
    """
    import supersuit as ss

    from experiments.rl.sb3_vec import SeededVecEnv

    if not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs: got {num_envs!r}; allowed: an integer >= 1")
    if not isinstance(num_cpus, int) or num_cpus < 1:
        raise ValueError(f"num_cpus: got {num_cpus!r}; allowed: an integer >= 1 (1 = no worker processes)")
    base = ss.pettingzoo_env_to_vec_env_v1(spec.make_flat(seed=None))
    # SuperSuit copies `base` with cloudpickle, so every copy is a fresh env; num_cpus 1 = in-process
    vec = ss.concat_vec_envs_v1(base, num_envs, num_cpus=num_cpus, base_class="stable_baselines3")
    vec = SeededVecEnv(vec)
    vec.seed(seed)
    return vec
