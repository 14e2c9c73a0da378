"""The RL view: fixed-size entity observations, steps from a neutral action and next-hop masks.

    import swarm_env
    env = swarm_env.rl_env("s3", neighbor_slots=8, session_slots=4)
    obs, infos = env.reset(seed=0)
    action = env.action_space(agent).sample(mask=obs[agent]["action_mask"])   # a random masked action
    env.neutral_action(agent)                                                 # changes nothing

`RLParallelEnv` is a PettingZoo `ParallelEnv` around the Dict env (`SwarmParallelEnv`), which stays
the truth: every RL action is turned into a Dict action, starting from the Dict env's
``keep_action`` and changing only what the RL action asks to change, and every RL observation is cut
from the agent's Dict observation (plus, for the route facts and the mask, the routing table, which a
path-vector routing protocol would give a node). The layout of both vectors, documented in
`swarm_env.wrappers.rl_layout`, depends only on the slot counts and the message size, so one policy
runs on every scenario.

Per agent the observation is ``{"observation": Box(-10, 10, (D,)), "action_mask": (S, K+1) int8}``
(PettingZoo's convention), the action ``{"continuous": Box(-1, 1, (C,)), "discrete":
MultiDiscrete}``; every agent has the same spaces (parameter sharing). The action space's
``sample(mask=obs[agent]["action_mask"])`` draws a random masked action.

**Slots.** Neighbour slots hold the K nodes of the Dict observation's neighbour table heard
strongest (received gain), ordered strongest first; the node's current next hops for its session
slots are kept in view first, so truncation (more neighbours than K) drops the weakest others.
Session slots hold the sessions in index order when there are at most S; with more, each node keeps
the S that concern it most (those it sources, then those it forwards, then those it terminates,
then the others, lowest index first), listed in index order. Empty slots are zeros with ``present``
0. A slot's meaning holds for one step: the action refers to the slots of the observation it answers.

**The next-hop mask** (``action_mask[j, k]``, session slot j, neighbour slot k; column K = keep,
always allowed) rules out: empty neighbour slots and empty session slots; sessions the node does not
forward (only the nodes on a session's route from its source, the destination excluded, may change
its next hop: the others have only keep); neighbours out of radio range (the neighbour cannot decode
this node at its full power; the node itself never occupies a slot); and loops (a neighbour whose
current route to the session's destination passes through this node). Since only nodes on the route
move and each moves to a node whose route avoids it, simultaneous masked choices keep the routing
table loop-free. ``mask_violation="clip"`` (default) turns a ruled-out choice into keep,
``"raise"`` raises an `ActionError` that names the agent, the entry and the allowed choices.

``next_hop_mask="local"`` keeps only the rules a node can check from its own Dict observation
(empty slots, sessions it forwards by its ``hop_index``, neighbours whose beacons it decodes) and
drops the loop rule, which needs the others' routes: the mask a deployed controller has
(`controllers.rl_local.local_mask`), so a policy trained under it meets no other mask when it runs
as the ``rl`` controller. Loops are then the policy's to avoid (a looping session delivers nothing).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarm_env.environment.actions import MOTION_VELOCITY
from swarm_env.environment.config import EnvConfig
from swarm_env.environment.observations import ROLE_ORDER
from swarm_env.environment.parallel import SwarmParallelEnv
from swarm_env.environment.rewards import RATE_FLOOR_BPS, RATE_REFERENCE_BPS
from swarm_env.errors import ActionError, ScenarioError, field_error
from swarm_env.scenario import Scenario
from swarm_env.wrappers.inner import InnerEnvPassThrough
from swarm_env.wrappers.rl_encode import (
    EMPTY_SLOT,
    LOG_RATE_SPAN,
    LOOP,
    NO_SESSION,
    NOT_FORWARDING,
    OBS_LIMIT,
    OUT_OF_RANGE,
    RLStatics,
    encode_observations,
    route_facts,
)
from swarm_env.wrappers.rl_layout import RLLayout

__all__ = ["LOG_RATE_SPAN", "RLActionSpace", "RLParallelEnv", "outgoing_message", "rl_env", "route_facts"]

RL_DEFAULTS: dict[str, Any] = {
    "neighbor_slots": 8, "session_slots": 4, "mask_violation": "clip", "global_info": False,
    "power_step_db": 3.0, "rate_step_octaves": 1.0, "messages": "on", "next_hop_mask": "global",
}
NEXT_HOP_MASKS = ("global", "local")
MASK_VIOLATIONS = ("clip", "raise")
# "zeroed": every node sends an all-zero message whatever its action says (the ablation of learned
# communication: the observation keeps its layout, nothing travels in it)
MESSAGE_MODES = ("on", "zeroed")
DICT_ENV_DEFAULT_NEIGHBORS = EnvConfig.max_neighbors

REASONS = {
    EMPTY_SLOT: "an empty neighbour slot",
    NO_SESSION: "an empty session slot (only keep)",
    NOT_FORWARDING: "a session this node does not forward (only the nodes on its route from the source "
                    "may change its next hop)",
    OUT_OF_RANGE: "out of radio range",
    LOOP: "a loop: that neighbour's route to the destination passes through this node",
}


class RLActionSpace(spaces.Dict):
    """The RL action space: a Dict of ``continuous`` (Box) and ``discrete`` (MultiDiscrete).

    ``sample(mask=...)`` also takes the observation's ``action_mask`` (S, K+1): the first S entries of
    ``discrete`` are drawn among the allowed next hops, the sub-band entry among all its choices."""

    def sample(self, mask: Any = None, probability: Any = None) -> dict[str, Any]:
        if mask is not None and not isinstance(mask, Mapping):
            mask = self.dict_mask(mask)
        return super().sample(mask=mask, probability=probability)

    def dict_mask(self, action_mask: Any) -> dict[str, Any]:
        """The action mask as gymnasium's Dict/MultiDiscrete sample mask."""
        nvec = self["discrete"].nvec
        arr = np.asarray(action_mask)
        if arr.ndim != 2 or arr.shape[0] > len(nvec) or arr.shape[1] != nvec[0]:
            raise field_error("action_mask", f"array of shape {arr.shape}", f"an array of shape (S, {nvec[0]})",
                              ActionError)
        rows = tuple(np.asarray(row, dtype=np.int8) for row in arr)
        rows += tuple(np.ones(int(n), dtype=np.int8) for n in nvec[arr.shape[0]:])
        return {"continuous": None, "discrete": rows}


def outgoing_message(requested: np.ndarray, mode: str) -> np.ndarray:
    """The message a node sends: the action's, or zeros where messages are ``zeroed``."""
    message = np.asarray(requested, dtype=np.float32)
    return np.zeros_like(message) if mode == "zeroed" else message.copy()


def _split_options(options: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the RL view's options with defaults, the Dict env's options); an unknown name raises."""
    env_names = {f.name for f in fields(EnvConfig)} | {"max_cycles"}
    allowed = sorted(set(RL_DEFAULTS) | env_names)
    rl = dict(RL_DEFAULTS)
    env: dict[str, Any] = {}
    for key, value in options.items():
        if key in RL_DEFAULTS:
            rl[key] = value
        elif key in env_names:
            env[key] = value
        else:
            raise ScenarioError(f"{key}: unknown rl_env option; allowed options: {', '.join(allowed)}", field=key)
    for key in ("neighbor_slots", "session_slots"):
        value = rl[key]
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise field_error(key, value, "an integer >= 1")
    if rl["mask_violation"] not in MASK_VIOLATIONS:
        raise field_error("mask_violation", rl["mask_violation"], MASK_VIOLATIONS)
    if rl["next_hop_mask"] not in NEXT_HOP_MASKS:
        raise field_error("next_hop_mask", rl["next_hop_mask"], NEXT_HOP_MASKS)
    if rl["messages"] not in MESSAGE_MODES:
        raise field_error("messages", rl["messages"], MESSAGE_MODES)
    if not isinstance(rl["global_info"], bool):
        raise field_error("global_info", rl["global_info"], (True, False))
    for key in ("power_step_db", "rate_step_octaves"):
        value = rl[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise field_error(key, value, "a finite number > 0")
    return rl, env


class RLParallelEnv(InnerEnvPassThrough, ParallelEnv):
    """The RL view of a `SwarmParallelEnv` (see the module docstring and `swarm_env.wrappers.rl_layout`)."""

    metadata: ClassVar[dict[str, Any]] = {
        **SwarmParallelEnv.metadata, "name": "swarmcontrol_rl_v0",
    }

    def __init__(self, scenario: str | Scenario = "s1", physics: str = "kinematic", **options: Any) -> None:
        rl, env_options = _split_options(options)
        self.options = dict(rl)
        self.neighbor_slots, self.session_slots = int(rl["neighbor_slots"]), int(rl["session_slots"])
        self.mask_violation = rl["mask_violation"]
        self.global_info = bool(rl["global_info"])
        self.messages = str(rl["messages"])
        self.next_hop_mask = str(rl["next_hop_mask"])
        self.power_step_db, self.rate_step_octaves = float(rl["power_step_db"]), float(rl["rate_step_octaves"])
        # the Dict env's neighbour table must hold at least K nodes for K slots to fill
        env_options.setdefault("max_neighbors", max(DICT_ENV_DEFAULT_NEIGHBORS, self.neighbor_slots))
        self.env = SwarmParallelEnv(scenario, physics=physics, **env_options)
        env = self.env
        sc = env.scenario
        self.scenario = sc
        self.render_mode = env.render_mode
        self.possible_agents = list(env.possible_agents)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        first_space = env.action_space(self.possible_agents[0])
        self._band_keep = int(first_space["sub_band"].n) - 1 if "sub_band" in first_space.spaces else None
        self.layout = RLLayout(self.neighbor_slots, self.session_slots, env.layout.message_size,
                               0 if self._band_keep is None else self._band_keep + 1)
        lay = self.layout
        self._obs_space = spaces.Dict({
            "observation": spaces.Box(-OBS_LIMIT, OBS_LIMIT, (lay.observation_size,), dtype=np.float32),
            "action_mask": spaces.Box(0, 1, (lay.session_slots, lay.neighbor_slots + 1), dtype=np.int8),
        })
        self._act_space = RLActionSpace({
            "continuous": spaces.Box(-1.0, 1.0, (lay.continuous_size,), dtype=np.float32),
            "discrete": spaces.MultiDiscrete(np.array(lay.discrete_nvec, dtype=np.int64)),
        })
        self._cont = lay.continuous_slices()
        # static facts
        n = sc.num_nodes
        self._n = n
        self._sources, self._destinations = sc.session_endpoints()
        self._session_ids = tuple(s.id for s in sc.sessions)
        self._p_min, self._p_max = sc.power_limits_dbm()
        self._min_rate = np.array([s.min_rate_bps for s in sc.sessions], dtype=float)
        self._max_rate = np.array([s.max_rate_bps for s in sc.sessions], dtype=float)
        self._raw_bps = float(sc.channel.raw_bit_rate_bps)
        self._packet_bits = float(sc.channel.packet_bits)
        lo, hi = np.asarray(sc.bounds.min_m, dtype=float), np.asarray(sc.bounds.max_m, dtype=float)
        self._centre, self._half_extent = (lo + hi) / 2.0, np.maximum((hi - lo) / 2.0, 1e-9)
        self._position_scale_m = float(max(np.max(hi - lo), 1e-9))
        self._max_speed = float(sc.flight.max_speed_mps)
        self._num_bands = max(int(sc.channel.num_channels), 1)
        self._role_index = np.array([ROLE_ORDER.index(nd.role) for nd in sc.nodes])
        # per-agent slot maps of the latest observation (node / session index, -1 = empty)
        self._slot_nodes = np.full((n, self.neighbor_slots), -1, dtype=np.int64)
        self._slot_sessions = np.full((n, self.session_slots), -1, dtype=np.int64)
        self._mask = np.zeros((n, self.session_slots, self.neighbor_slots + 1), dtype=np.int8)
        self._reason = np.zeros((n, self.session_slots, self.neighbor_slots), dtype=np.int8)
        self._chain_pos = np.full((len(self._session_ids), n), -1, dtype=np.int64)
        self.statics = RLStatics.of(sc, lay, self.next_hop_mask)
        self._has_reset = False

    # --- spaces ---------------------------------------------------------------------------
    @property
    def agents(self) -> list[str]:
        return self.env.agents

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._obs_space

    def action_space(self, agent: str) -> RLActionSpace:
        return self._act_space

    # --- API ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        _, infos = self.env.reset(seed=seed, options=options)
        self._has_reset = True
        agents = list(self.env.agents)
        return self._encode_agents(agents), self._infos(infos, agents)

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self._has_reset:
            raise RuntimeError("step() called before reset()")
        if not self.env.agents:
            return {}, {}, {}, {}, {}
        if not isinstance(actions, Mapping):
            raise field_error("actions", type(actions).__name__, "a mapping agent -> action", ActionError)
        for a in actions:
            if a not in self._index:
                raise field_error("actions", a, f"live agents {self.env.agents}", ActionError)
        dict_actions = {a: self.dict_action(a, act) for a, act in actions.items()}
        # the Dict env steps without building per-agent dicts: the RL view cuts its rows from the arrays
        stepped, rewards, terminations, truncations, infos = self.env.advance(dict_actions)
        encoded = self._encode_agents(stepped)
        if self.env.render_mode == "human":
            self.env.render()
        return encoded, rewards, terminations, truncations, self._infos(infos, stepped)

    def fail_node(self, agent: str) -> None:
        """Knock a node out from the next step on (`SwarmParallelEnv.fail_node`)."""
        self.env.fail_node(agent)

    def set_objective(self, objective: str) -> None:
        """Score with another objective from the next step on (`SwarmParallelEnv.set_objective`)."""
        self.env.set_objective(objective)

    # --- actions --------------------------------------------------------------------------
    def neutral_action(self, agent: str) -> dict[str, np.ndarray]:
        """The action that changes nothing: keep power, next hops, rates (AIMD) and sub-band; hover;
        a zero message. Stepping it does what the Dict env's ``keep_action`` does."""
        self._agent_index(agent)
        lay = self.layout
        discrete = [lay.keep_hop] * lay.session_slots + ([self._band_keep] if self._band_keep is not None else [])
        return {"continuous": np.zeros(lay.continuous_size, dtype=np.float32),
                "discrete": np.array(discrete, dtype=np.int64)}

    def slot_nodes(self, agent: str) -> tuple[str | None, ...]:
        """The node id in each neighbour slot of the agent's latest observation (None = empty)."""
        ids = self.scenario.node_ids
        return tuple(ids[v] if v >= 0 else None for v in self._slot_nodes[self._agent_index(agent)])

    def slot_sessions(self, agent: str) -> tuple[str | None, ...]:
        """The session id in each session slot of the agent's latest observation (None = empty)."""
        return tuple(self._session_ids[s] if s >= 0 else None for s in self._slot_sessions[self._agent_index(agent)])

    def dict_action(self, agent: str, action: Any) -> dict[str, Any]:
        """The Dict env action an RL action stands for: the Dict env's ``keep_action`` with the
        requested steps applied. Invalid input raises `ActionError` naming the field."""
        i = self._agent_index(agent)
        lay = self.layout
        path = f"actions[{agent!r}]"
        if not isinstance(action, Mapping) or set(action) != {"continuous", "discrete"}:
            got = sorted(action) if isinstance(action, Mapping) else type(action).__name__
            raise field_error(path, got, "a mapping with keys 'continuous' and 'discrete' "
                                         "(env.neutral_action(agent) is one)", ActionError)
        cont = self._continuous(path, action["continuous"])
        disc = self._discrete(path, action["discrete"])
        out = dict(self.env.keep_action(agent))
        c = self._cont
        step = float(cont[c["power_step"]][0])
        if step != 0.0:
            power = float(out["tx_power_dbm"][0]) + step * self.power_step_db
            out["tx_power_dbm"] = np.array([np.clip(power, self._p_min[i], self._p_max[i])], dtype=np.float32)
        rate_steps = cont[c["rate_step"]]
        for j, s in enumerate(self._slot_sessions[i]):
            if s >= 0 and rate_steps[j] != 0.0 and self._sources[s] == i:
                rate = float(out["source_rate_bps"][s]) * 2.0 ** (float(rate_steps[j]) * self.rate_step_octaves)
                out["set_rate"][s] = 1
                out["source_rate_bps"][s] = np.float32(np.clip(rate, self._min_rate[s], self._max_rate[s]))
        velocity = cont[c["velocity"]]
        if np.any(velocity != 0.0):
            out["motion_mode"] = MOTION_VELOCITY
            out["velocity_mps"] = (velocity * self._max_speed).astype(np.float32)
        out["message"] = outgoing_message(cont[c["message"]], self.messages)
        next_hop = np.array(out["next_hop"], dtype=np.int64)
        for j in range(lay.session_slots):
            choice = int(disc[j])
            if choice == lay.keep_hop:
                continue
            if self._mask[i, j, choice]:
                next_hop[self._slot_sessions[i, j]] = self._slot_nodes[i, choice]
            elif self.mask_violation == "raise":
                raise self._mask_error(path, i, j, choice)
        out["next_hop"] = next_hop
        if self._band_keep is not None:
            band = int(disc[lay.session_slots])
            if band != self._band_keep:
                out["sub_band"] = band
        return out

    def _continuous(self, path: str, value: Any) -> np.ndarray:
        field = f"{path}.continuous"
        size = self.layout.continuous_size
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise field_error(field, value, f"{size} numbers in [-1, 1]", ActionError) from None
        if arr.shape != (size,):
            raise field_error(field, f"array of shape {arr.shape}", f"an array of shape ({size},)", ActionError)
        if not np.isfinite(arr).all():
            raise field_error(field, arr.tolist(), "finite numbers (no NaN or infinity)", ActionError)
        outside = np.flatnonzero((arr < -1.0) | (arr > 1.0))
        if outside.size:
            if self.env.config.action_out_of_bounds == "raise":
                k = int(outside[0])
                name = next(f"{key}[{k - sl.start}]" for key, sl in self._cont.items() if sl.start <= k < sl.stop)
                raise field_error(f"{field}[{k}] ({name})", float(arr[k]), "a number in [-1, 1]", ActionError)
            arr = np.clip(arr, -1.0, 1.0)
        return arr

    def _discrete(self, path: str, value: Any) -> np.ndarray:
        field = f"{path}.discrete"
        nvec = np.array(self.layout.discrete_nvec)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise field_error(field, value, f"integers in [0, {(nvec - 1).tolist()}]", ActionError) from None
        if arr.shape != nvec.shape:
            raise field_error(field, f"array of shape {arr.shape}", f"an array of shape {nvec.shape}", ActionError)
        if not np.isfinite(arr).all() or (arr != np.round(arr)).any() or (arr < 0).any() or (arr >= nvec).any():
            raise field_error(field, arr.tolist(), f"integers in [0, {(nvec - 1).tolist()}] "
                              f"(next hop: neighbour slot 0..{self.neighbor_slots - 1} or "
                              f"{self.neighbor_slots} = keep)", ActionError)
        return arr.astype(np.int64)

    def _mask_error(self, path: str, i: int, j: int, choice: int) -> ActionError:
        s = int(self._slot_sessions[i, j])
        session = f"session {self._session_ids[s]!r}" if s >= 0 else "an empty session slot"
        allowed = [str(k) for k in np.flatnonzero(self._mask[i, j, :-1])]
        keep = self.layout.keep_hop
        reason = REASONS.get(int(self._reason[i, j, choice]), "ruled out")
        return field_error(
            f"{path}.discrete[{j}]", choice,
            f"{', '.join([*allowed, str(keep)])} ({keep} = keep) for the next hop of {session}; "
            f"slot {choice} is {reason} (mask_violation='clip' turns it into keep)", ActionError)

    def _agent_index(self, agent: str) -> int:
        if agent not in self._index:
            raise field_error("agent", agent, self.possible_agents, ActionError)
        return self._index[agent]

    # --- observations ---------------------------------------------------------------------
    def _encode_agents(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        """The RL observations of ``agents``, cut from the Dict env's view arrays."""
        if not agents:
            return {}
        idx = np.array([self._index[a] for a in agents])
        w = self.env._world  # the routing table and radio range (what a routing protocol tells a node)
        facts = route_facts(w.next_hop, self._sources, self._destinations)
        self._chain_pos = facts[0]  # for the infos of the same step
        arrays = {key: value[idx] for key, value in self.env.view_arrays().items()}
        enc = encode_observations(self.statics, arrays, idx, np.zeros(idx.size, dtype=np.int64),
                                  tuple(f[None] for f in facts), w.in_range[None])
        self._slot_nodes[idx], self._slot_sessions[idx] = enc.slot_nodes, enc.slot_sessions
        self._mask[idx], self._reason[idx] = enc.mask, enc.reason
        return {a: {"observation": enc.vector[r], "action_mask": enc.mask[r].copy()} for r, a in enumerate(agents)}

    # --- infos ----------------------------------------------------------------------------
    def _infos(self, inner: Mapping[str, dict], agents: list[str]) -> dict[str, dict]:
        w = self.env._world
        ids, sids = self.scenario.node_ids, self._session_ids
        chain_pos = self._chain_pos
        throughput = np.asarray(w.throughput_bps, dtype=float)
        sinr = np.asarray(w.radio_state.sinr, dtype=float)
        network = self._network_summary(throughput, np.asarray(w.session_active, dtype=bool)) if self.global_info \
            else None
        out = {}
        for a in agents:
            i = self._index[a]
            own = np.flatnonzero(self._sources == i)
            routed = np.flatnonzero((chain_pos[:, i] >= 0) | (self._sources == i))
            hops = {sids[s]: (ids[int(w.next_hop[s, i])] if w.next_hop[s, i] >= 0 else None) for s in routed}
            with np.errstate(divide="ignore"):
                out_sinr = {sids[s]: float(10.0 * np.log10(sinr[i, int(w.next_hop[s, i])]))
                            for s in routed if w.next_hop[s, i] >= 0}
            info = {
                **inner.get(a, {}),
                "throughput_bps": float(throughput[own].sum()),
                "session_throughput_bps": {sids[s]: float(throughput[s]) for s in own},
                "tx_power_dbm": float(w.tx_power_dbm[i]),
                "queue_bits": float(np.sum(w.queues_bits[:, i])),
                "next_hops": hops,
                "out_link_sinr_db": out_sinr,
            }
            if network is not None:
                info["network"] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in network.items()}
            out[a] = info
        return out

    def _network_summary(self, throughput: np.ndarray, active: np.ndarray) -> dict[str, Any]:
        rates = throughput[active]
        logs = np.log(np.maximum(rates, RATE_FLOOR_BPS))
        return {
            "session_throughput_bps": {sid: float(r) for sid, r in zip(self._session_ids, throughput, strict=True)},
            "active_sessions": [sid for sid, on in zip(self._session_ids, active, strict=True) if on],
            "total_throughput_bps": float(rates.sum()),
            # the max_log_rate objective: sum over active sessions of ln(r / 1 kbit/s), r floored at 1 bit/s
            "sum_log_rate": float(np.sum(logs - math.log(RATE_REFERENCE_BPS))),
            "geometric_mean_rate_bps": float(np.exp(logs.mean())) if rates.size else 0.0,
            "min_session_rate_bps": float(rates.min()) if rates.size else 0.0,
        }


def rl_env(scenario: str | Scenario = "s1", physics: str = "kinematic", **options: Any) -> RLParallelEnv:
    """The RL view of ``swarm_env.parallel_env(scenario, physics, **options)`` (see `RLParallelEnv`)."""
    return RLParallelEnv(scenario, physics=physics, **options)
