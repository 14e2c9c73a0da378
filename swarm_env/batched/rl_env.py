"""The RL view over B worlds: `swarm_env.batched_env(scenario, num_worlds=B)`.

    import swarm_env
    env = swarm_env.batched_env("s3", num_worlds=1024)
    obs, infos = env.reset(seed=0)                  # world k starts with seed 0 + k
    actions = {a: env.neutral_actions() for a in env.possible_agents}
    obs, rewards, terminations, truncations, infos = env.step(actions)
    env.snapshot(5)                                 # world 5's Snapshot, as the single env gives it

Every array has a leading world axis: ``obs[agent]["observation"]`` is (B, D), ``action_mask``
(B, S, K+1), ``rewards[agent]`` (B,); an action is ``{"continuous": (B, C), "discrete": (B, D_d)}``.
`step_arrays` takes and returns the same as (B, N, ...) blocks, which the vector-env adapters use.

World k behaves exactly as ``swarm_env.rl_env(scenario, **options)`` reset with its seed and given
world k's actions (tests/env/test_batched_rl_env.py): the world is `BatchedWorld`, the Dict views
`view_arrays`, the RL vectors and masks `encode_observations`, the actions `decode_rl_actions` —
each the single env's own formula with a world axis.

**Auto-reset.** A world whose episode ends (``max_periods`` reached) starts its next episode at once,
with seed ``seed + k + B·e`` for its e-th further episode (fresh entropy when reset without a seed).
The observation returned for it is the new episode's first; the last one of the old episode is in
``infos["final_observation"]`` (and its global state in ``infos["final_state"]``), and
``infos["episode_done"]`` (B,) marks those worlds.

**Failed nodes.** `fail_node(world, agent)`: from the next step the node's actions are its keep
action, its agent terminates at that step (``terminations[agent][world]``) and stays out
(``infos["alive"]`` (B, N)) until its world resets.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from swarm_env.batched.rl_actions import RLActionRules, decode_rl_actions
from swarm_env.batched.world import BatchedWorld, seeds_for_worlds
from swarm_env.batched.worlds import check_num_worlds
from swarm_env.environment.actions import stacked_box_bounds
from swarm_env.environment.observations import view_arrays
from swarm_env.environment.rewards import node_terms, session_terms
from swarm_env.environment.snapshot import Snapshot
from swarm_env.errors import ActionError, ScenarioError, field_error
from swarm_env.scenario import Scenario
from swarm_env.wrappers.rl import RLParallelEnv
from swarm_env.wrappers.rl_encode import EncodedObservations, encode_observations, route_facts

BACKENDS = ("numpy", "torch")


def check_backend(backend: Any, device: Any) -> None:
    """A known backend, and for torch an installed torch and a device that is there; else one error
    naming the field and what is allowed."""
    if backend not in BACKENDS:
        raise field_error("backend", backend, BACKENDS, ScenarioError)
    if backend == "numpy":
        if device is not None and str(device) != "cpu":
            raise field_error("device", device, "None or 'cpu' for the numpy backend", ScenarioError)
        return
    try:
        import torch
    except ImportError:
        raise ScenarioError("backend: got 'torch', but torch is not installed; install it with "
                            "`pip install torch==2.13.0` then `pip install -e .[rl]`, or use backend='numpy'",
                            field="backend") from None
    try:
        dev = torch.device("cpu" if device is None else device)
    except (RuntimeError, TypeError) as exc:
        raise field_error("device", device, "a torch device such as 'cpu' or 'cuda:0'", ScenarioError) from exc
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if (dev.index or 0) >= count:
            there = [f"cuda:{k}" for k in range(count)] or ["no CUDA device"]
            raise field_error("device", device, f"'cpu' or a device that is present ({', '.join(there)})",
                              ScenarioError)
    elif dev.type != "cpu":
        raise field_error("device", device, "'cpu' or 'cuda:<index>'", ScenarioError)
    raise ScenarioError("backend: got 'torch'; the torch backend of the batched world is not built yet in this "
                        "version; allowed now: 'numpy'", field="backend")


class BatchedRLEnv:
    """B worlds of one scenario behind the RL view (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"name": "swarmcontrol_rl_batched_v0"}

    def __init__(self, scenario: str | Scenario = "s1", num_worlds: int = 1, backend: str = "numpy",
                 device: Any = None, **options: Any) -> None:
        self.num_worlds = check_num_worlds(num_worlds)
        check_backend(backend, device)
        self.backend, self.device = backend, device
        physics = options.pop("physics", "kinematic")
        if physics != "kinematic":
            raise field_error("physics", physics, "'kinematic' (the batched world has no PyBullet backend)",
                              ScenarioError)
        if options.get("render_mode") is not None:
            raise field_error("render_mode", options["render_mode"], "None (render one world with "
                              "swarm_env.rl_env and the seed seed + k)", ScenarioError)
        # one single RL env of the scenario holds the spaces, layouts and constants (it is never stepped)
        self.template = t = RLParallelEnv(scenario, physics="kinematic", **options)
        self.scenario = t.scenario
        self.config = t.env.config
        self.max_periods = t.env.max_periods
        self.layout = t.layout
        self.possible_agents = list(t.possible_agents)
        self.agents = list(self.possible_agents)
        self.world = BatchedWorld(self.scenario, self.config, self.num_worlds)
        spaces = {a: t.env.action_space(a) for a in self.possible_agents}
        lay = t.layout
        self.rules = RLActionRules(
            num_nodes=self.scenario.num_nodes, num_sessions=len(self.scenario.sessions),
            neighbor_slots=lay.neighbor_slots, session_slots=lay.session_slots,
            continuous_slices=lay.continuous_slices(), discrete_nvec=np.array(lay.discrete_nvec, dtype=np.int64),
            band_keep=t._band_keep, sources=self.world.sources, p_min_dbm=self.world.p_min_dbm,
            p_max_dbm=self.world.p_max_dbm, min_rate_bps=self.world.min_rate_bps,
            max_rate_bps=self.world.max_rate_bps, max_speed_mps=float(self.scenario.flight.max_speed_mps),
            power_step_db=t.power_step_db, rate_step_octaves=t.rate_step_octaves, messages=t.messages,
            mask_violation=t.mask_violation, out_of_bounds=self.config.action_out_of_bounds,
            bounds=stacked_box_bounds(spaces, self.possible_agents), agents=tuple(self.possible_agents),
        )
        n, b = self.scenario.num_nodes, self.num_worlds
        self._node_of_row = np.tile(np.arange(n), b)
        self._world_of_row = np.repeat(np.arange(b), n)
        self._enc: EncodedObservations | None = None
        self._last: dict[str, np.ndarray] = {}
        self._seeds: list[int | None] = [None] * b
        self._episodes = np.zeros(b, dtype=np.int64)
        self.alive = np.ones((b, n), dtype=bool)
        self.episode_return = np.zeros(b)
        self._has_reset = False

    # --- spaces ---------------------------------------------------------------------------
    def observation_space(self, agent: str):
        """One world's observation space of ``agent`` (the arrays add the world axis in front)."""
        return self.template.observation_space(agent)

    def action_space(self, agent: str):
        """One world's action space of ``agent`` (actions add the world axis in front)."""
        return self.template.action_space(agent)

    # --- API ------------------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int | None] | None = None, options: dict | None = None
              ) -> tuple[dict, dict]:
        """Start every world: world k with ``seed + k`` (an int) or ``seed[k]`` (a sequence)."""
        self._seeds = seeds_for_worlds(seed, self.num_worlds)
        self._episodes[:] = 0
        self.world.reset(self._seeds)
        self.alive[:] = True
        self.episode_return[:] = 0.0
        self._has_reset = True
        obs = self._observe()
        return self._per_agent(obs), self._infos(np.zeros(self.num_worlds, dtype=bool), None, self._step_figures())

    def step(self, actions: Mapping[str, Mapping[str, Any]]) -> tuple[dict, dict, dict, dict, dict]:
        """One control period in every world; ``actions[agent]`` = ``{"continuous": (B, C), "discrete":
        (B, D_d)}`` for every agent."""
        self._require_reset()
        if not isinstance(actions, Mapping):
            raise field_error("actions", type(actions).__name__, "a mapping agent -> action", ActionError)
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise field_error("actions", unknown[0], f"agents {self.possible_agents}", ActionError)
        missing = [a for a in self.possible_agents if a not in actions]
        if missing:
            raise field_error(f"actions[{missing[0]!r}]", "<missing>", "an action for every agent (failed "
                              "agents' actions are ignored)", ActionError)
        parts = []
        for key in ("continuous", "discrete"):
            rows = []
            for a in self.possible_agents:
                act = actions[a]
                if not isinstance(act, Mapping) or set(act) != {"continuous", "discrete"}:
                    got = sorted(act) if isinstance(act, Mapping) else type(act).__name__
                    raise field_error(f"actions[{a!r}]", got, "a mapping with keys 'continuous' and 'discrete'",
                                      ActionError)
                rows.append(np.asarray(act[key], dtype=float))
            shapes = {r.shape for r in rows}
            if len(shapes) != 1:
                raise field_error(f"actions[...].{key}.shape", sorted(shapes),
                                  "one (worlds, size) shape for all agents", ActionError)
            parts.append(np.stack(rows, axis=1))
        obs, rewards, terminated, truncated, infos = self.step_arrays(*parts)
        agents = self.possible_agents
        return (self._per_agent(obs), {a: rewards[:, i] for i, a in enumerate(agents)},
                {a: terminated[:, i] for i, a in enumerate(agents)}, {a: truncated[:, i] for i, a in enumerate(agents)},
                infos)

    def step_arrays(self, continuous: np.ndarray, discrete: np.ndarray
                    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict]:
        """`step` on (B, N, C) and (B, N, D_d) blocks; returns observations {"observation": (B, N, D),
        "action_mask": (B, N, S, K+1)}, rewards, terminations, truncations (B, N) and the infos."""
        self._require_reset()
        w = self.world
        for name, arr in (("continuous", continuous), ("discrete", discrete)):
            if np.shape(arr)[:1] != (self.num_worlds,):
                raise field_error(f"actions.{name}.shape", np.shape(arr), f"({self.num_worlds}, ...) worlds first",
                                  ActionError)
        failed = w.failed.copy()
        commands = decode_rl_actions(self.rules, continuous, discrete, self._enc, w.tx_power_dbm, w.positions_m,
                                     w.next_hop, w.source_rate_bps, w.requested_sub_band, failed)
        w.step(commands)
        rewards = self._rewards()
        self.episode_return += rewards.sum(axis=1)
        terminated = failed & self.alive
        self.alive &= ~failed
        done = w.step_count >= self.max_periods
        truncated = np.broadcast_to(done[:, None], self.alive.shape).copy()
        obs = self._observe()
        measured = self._step_figures()  # this period's figures, before any world starts again
        final = final_state = None
        if done.any():
            final_state = self.state()
            final = self._per_agent({"observation": obs["observation"].copy(),
                                     "action_mask": obs["action_mask"].copy()})
            worlds = np.flatnonzero(done)
            self._episodes[worlds] += 1
            seeds = [None if self._seeds[k] is None else self._seeds[k] + self.num_worlds * int(self._episodes[k])
                     for k in worlds]
            w.reset_worlds(worlds, seeds)
            self.alive[worlds] = True
            obs = self._observe()
        infos = self._infos(done, final, measured)
        infos["final_state"] = final_state
        self.episode_return[done] = 0.0
        return obs, rewards, terminated, truncated, infos

    def observation_arrays(self) -> dict[str, np.ndarray]:
        """The latest observations as blocks: ``observation`` (B, N, D), ``action_mask`` (B, N, S, K+1)."""
        self._require_reset()
        return dict(self._last)

    def state(self) -> np.ndarray:
        """(B, G) each world's global state for centralized critics (`SwarmParallelEnv.state`)."""
        w = self.world
        b = self.num_worlds
        return np.concatenate([w.positions_m.reshape(b, -1), w.tx_power_dbm, w.queues_bits.reshape(b, -1) / 8192.0,
                               w.source_rate_bps / 1e3], axis=1).astype(np.float32)

    def neutral_actions(self) -> dict[str, np.ndarray]:
        """Every world's action that changes nothing (`RLParallelEnv.neutral_action`), for one agent."""
        one = self.template.neutral_action(self.possible_agents[0])
        return {key: np.repeat(value[None], self.num_worlds, axis=0) for key, value in one.items()}

    def fail_node(self, world: int, agent: str) -> None:
        """Knock a node of one world out from the next step on (`SwarmParallelEnv.fail_node`)."""
        self._require_reset()
        if agent not in self.possible_agents:
            raise field_error("agent", agent, self.possible_agents, ScenarioError)
        if isinstance(world, bool) or not isinstance(world, (int, np.integer)) or not 0 <= world < self.num_worlds:
            raise field_error("world", world, f"an integer in 0..{self.num_worlds - 1}", ScenarioError)
        self.world.fail(int(world), self.possible_agents.index(agent))

    def set_objective(self, objective: str) -> None:
        """Score every world with another objective from the next step on (`SwarmParallelEnv.set_objective`)."""
        self.config = replace(self.config, objective=objective)  # EnvConfig checks the name
        self.world.config = self.config

    def snapshot(self, world: int) -> Snapshot:
        """World ``world``'s true state, equal to the single env's `snapshot` (never for policies)."""
        self._require_reset()
        return self.world.snapshot(world)

    def close(self) -> None:
        self.world.close()

    # --- pieces ---------------------------------------------------------------------------
    def _require_reset(self) -> None:
        if not self._has_reset:
            raise RuntimeError("step() called before reset()")

    def _observe(self) -> dict[str, np.ndarray]:
        w = self.world
        b, n = self.num_worlds, self.scenario.num_nodes
        arrays = view_arrays(w.batched_view_inputs(), self.template.env.layout, *self.template.env._obs_bounds)
        rows = {key: value.reshape(b * n, *value.shape[2:]) for key, value in arrays.items()}
        facts = route_facts(w.next_hop, w.sources, w.destinations)
        self._enc = enc = encode_observations(self.template.statics, rows, self._node_of_row, self._world_of_row,
                                              facts, w.in_range)
        self._last = {"observation": enc.vector.reshape(b, n, -1),
                      "action_mask": enc.mask.reshape(b, n, *enc.mask.shape[1:])}
        return self._last

    def _per_agent(self, obs: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
        return {a: {"observation": obs["observation"][:, i], "action_mask": obs["action_mask"][:, i]}
                for i, a in enumerate(self.possible_agents)}

    def _rewards(self) -> np.ndarray:
        """(B, N) the Dict env's `split_rewards`, world by world as arrays."""
        w = self.world
        cfg = self.config
        n = w.n
        weight = float(np.sum(w.p_max_w) * 1e3)
        per_session = session_terms(cfg.objective, w.throughput_bps, w.session_active, w.min_rate_bps, weight)
        per_node = node_terms(cfg.objective, w.tx_power_w, w.on_air > 0)
        if cfg.reward_split == "shared":
            total = per_session.sum(axis=1) + per_node.sum(axis=1)
            return np.repeat((total / n)[:, None], n, axis=1)
        rewards = per_node.copy()
        s_idx = np.arange(w.num_sessions)
        routed = w.hop_index[:, s_idx, w.destinations] >= 0  # (B, S): the path reaches the destination
        for s in s_idx:
            members = np.where(routed[:, s, None], w.hop_index[:, s, :] >= 0, np.arange(n) == w.sources[s])
            rewards += np.where(members, (per_session[:, s] / members.sum(axis=1))[:, None], 0.0)
        return rewards

    def _step_figures(self) -> dict[str, np.ndarray]:
        w = self.world
        return {"session_throughput_bps": w.throughput_bps.copy(), "session_active": w.session_active.copy(),
                "step": w.step_count.copy()}

    def _infos(self, done: np.ndarray, final: dict | None, measured: dict[str, np.ndarray]) -> dict[str, Any]:
        """World-level figures of the period just stepped (for a world that has started again, of the
        period that ended its episode) and which agents are alive in the returned observations."""
        return {"alive": self.alive.copy(), "episode_done": done, "final_observation": final,
                "episode_return": self.episode_return.copy(), **measured}


def batched_env(scenario: str | Scenario = "s1", num_worlds: int = 1, backend: str = "numpy", device: Any = None,
                **options: Any) -> BatchedRLEnv:
    """B worlds of ``scenario`` behind the RL view (`BatchedRLEnv`); ``options`` are `rl_env`'s."""
    return BatchedRLEnv(scenario, num_worlds, backend=backend, device=device, **options)


__all__ = ["BACKENDS", "BatchedRLEnv", "batched_env", "check_backend"]
