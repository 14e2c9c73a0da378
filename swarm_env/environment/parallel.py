"""The PettingZoo `ParallelEnv`: one agent per node, one step per control period."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarm_env.environment.actions import MOTION_HOVER, gather_commands, stacked_box_bounds
from swarm_env.environment.config import EnvConfig
from swarm_env.environment.observations import build_views, view_arrays
from swarm_env.environment.render import draw, render_rgb
from swarm_env.environment.rewards import split_rewards
from swarm_env.environment.snapshot import Snapshot
from swarm_env.environment.spaces import POSITION_MARGIN_M, Layout, action_space, observation_space
from swarm_env.environment.world import SwarmWorld
from swarm_env.errors import ScenarioError
from swarm_env.scenario import Scenario
from swarm_env.scenarios import get as get_scenario


class SwarmParallelEnv(ParallelEnv):
    """A drone network: PyBullet (or point-mass) flight, SDR interference, multi-hop routing, TCP.

    Observations are each node's register-plane view plus received messages, actions set its
    motion, tx power, next hops, source rate and outgoing message (see `swarm_env.environment.spaces`).
    Rewards follow the chosen objective (`swarm_env.environment.rewards`). Episodes never terminate;
    they truncate after ``max_periods`` control periods.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array", "human"], "name": "swarmcontrol_v0", "is_parallelizable": True, "render_fps": 2,
    }

    def __init__(self, scenario: str | Scenario = "s1", **options: Any) -> None:
        if "max_cycles" in options:  # PettingZoo's conventional name
            options["max_periods"] = options.pop("max_cycles")
        self.scenario = get_scenario(scenario)
        self.config = EnvConfig.from_options(**options)
        self.render_mode = self.config.render_mode
        self.max_periods = self.config.max_periods or self.scenario.max_periods
        self.layout = Layout.of(self.scenario, self.config)
        self.possible_agents = list(self.scenario.node_ids)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._observation_spaces = {
            a: observation_space(self.scenario, self.config, i) for i, a in enumerate(self.possible_agents)
        }
        self._action_spaces = {
            a: action_space(self.scenario, self.config, i) for i, a in enumerate(self.possible_agents)
        }
        self._action_bounds = stacked_box_bounds(self._action_spaces, self.possible_agents)
        self._world = SwarmWorld(self.scenario, self.config)
        lo = np.minimum(np.asarray(self.scenario.bounds.min_m) - POSITION_MARGIN_M, 0.0)
        hi = np.asarray(self.scenario.bounds.max_m) + POSITION_MARGIN_M
        self._obs_bounds = (lo, hi)
        self._figure = None
        self._has_reset = False

    # --- spaces ---------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Dict:
        return self._action_spaces[agent]

    # --- API ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self._world.reset(seed)
        self.agents = list(self.possible_agents)
        self._has_reset = True
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self._has_reset:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            return {}, {}, {}, {}, {}
        stepped, rewards, terminations, truncations, infos = self.advance(actions)
        obs = self._observations(stepped)
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def advance(self, actions: dict[str, Any]) -> tuple[list[str], dict, dict, dict, dict]:
        """`step` without building the observations: (the agents that stepped, rewards, terminations,
        truncations, infos). For views that cut their own observations from the world (the RL view)."""
        world = self._world
        failed_now = [a for a in self.agents if world.failed[self._index[a]]]
        failed_set = set(failed_now)
        required = [a for a in self.agents if a not in failed_set]
        required_set = set(required)
        # every node has a row in the command arrays: failed or departed nodes keep still
        full = {a: self.keep_action(a) for a in self.possible_agents if a not in required_set}
        full.update({a: v for a, v in actions.items() if a not in failed_set})
        commands = gather_commands(full, self.possible_agents, self._action_spaces, world.sources,
                                   self.config.action_out_of_bounds, self._action_bounds,
                                   required=required)
        world.step(commands)
        rewards_arr = split_rewards(
            self.config.objective, self.config.reward_split, world.throughput_bps, world.session_active,
            world.min_rate_bps, world.tx_power_w, world.on_air > 0, world.p_max_w, self._reward_members(),
        )
        stepped = list(self.agents)
        rewards = {a: float(rewards_arr[self._index[a]]) for a in self.agents}
        truncated = world.step_count >= self.max_periods
        terminations = {a: a in failed_set for a in self.agents}
        truncations = dict.fromkeys(self.agents, truncated)
        infos = {a: ({"failed": True} if a in failed_set else {}) for a in self.agents}
        self.agents = [] if truncated else [a for a in self.agents if a not in failed_set]
        return stepped, rewards, terminations, truncations, infos

    def fail_node(self, agent: str) -> None:
        """Knock a node out from the next step on: its radio goes silent, it forwards and relays
        nothing, its queued bits are lost and it hovers where it is. Its agent terminates at that
        step. Sessions from or to it stop. (For robustness experiments.)"""
        if agent not in self.possible_agents:
            raise ScenarioError(f"agent: got {agent!r}; allowed: {', '.join(self.possible_agents)}")
        if not self._has_reset:
            raise RuntimeError("fail_node() called before reset()")
        self._world.fail(self._index[agent])

    def set_objective(self, objective: str) -> None:
        """Score the episode with another objective from the next step on (live objective switching)."""
        self.config = replace(self.config, objective=objective)
        self._world.config = self.config

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        snap = self.snapshot()
        if self.render_mode == "rgb_array":
            return render_rgb(self.scenario, snap)
        import matplotlib.pyplot as plt

        if self._figure is None:
            plt.ion()
            self._figure = plt.figure(figsize=(10, 4.6))
        draw(self.scenario, snap, self._figure)
        self._figure.canvas.draw_idle()
        plt.pause(0.001)
        return None

    def close(self) -> None:
        self._world.close()
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None

    def state(self) -> np.ndarray:
        """A global state vector (positions, powers, queues, rates) for centralized critics."""
        w = self._world
        return np.concatenate([w.positions_m.ravel(), w.tx_power_dbm, w.queues_bits.ravel() / 8192.0,
                               w.source_rate_bps / 1e3]).astype(np.float32)

    # --- extras ---------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The true state (for logging and tests; policies must never see it)."""
        if not self._has_reset:
            raise RuntimeError("snapshot() called before reset()")
        return self._world.snapshot()

    def keep_action(self, agent: str) -> dict[str, np.ndarray | int]:
        """An action that changes nothing: hover, same power, same next hops, AIMD rates, zero message."""
        i = self._index[agent]
        w = self._world
        space = self._action_spaces[agent]
        keep = {}
        if "sub_band" in space.spaces:  # the band it asked for, else the plan's rule
            asked = int(w.requested_sub_band[i])
            keep["sub_band"] = asked if 0 <= asked < space["sub_band"].n - 1 else space["sub_band"].n - 1
        return {
            "motion_mode": MOTION_HOVER,
            "velocity_mps": np.zeros(3, dtype=np.float32),
            "position_m": np.clip(w.positions_m[i], space["position_m"].low, space["position_m"].high
                                  ).astype(np.float32),
            "tx_power_dbm": np.array([w.tx_power_dbm[i]], dtype=np.float32),
            "next_hop": np.where(w.next_hop[:, i] < 0, self.layout.num_nodes, w.next_hop[:, i]).astype(np.int64),
            "set_rate": np.zeros(self.layout.num_sessions, dtype=np.int8),
            "source_rate_bps": np.clip(w.source_rate_bps, space["source_rate_bps"].low,
                                       space["source_rate_bps"].high).astype(np.float32),
            "message": np.zeros(self.layout.message_size, dtype=np.float32),
            **keep,
        }

    def _reward_members(self) -> list[tuple[int, ...]]:
        paths = self._world.paths()
        return [path if path else (int(self._world.sources[s]),) for s, path in enumerate(paths)]

    def _observations(self, agents: list[str] | None = None) -> dict[str, dict]:
        views = build_views(self._world.view_inputs(), self.layout, *self._obs_bounds)
        return {a: views[self._index[a]] for a in (self.agents if agents is None else agents)}

    def view_arrays(self) -> dict[tuple[str, str], np.ndarray]:
        """Every node's observation fields as (N, ...) arrays (`view_arrays`), row i = node i."""
        return view_arrays(self._world.view_inputs(), self.layout, *self._obs_bounds)
