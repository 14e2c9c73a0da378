"""A trained stable-baselines3 model as a per-agent `Policy` (parameter sharing: one network, every node).

The model acts in the flat view of `swarm_env.wrappers.FlatParallelEnv`: a ``Box(-1, 1)`` observation
(the Dict observation flattened by ``gymnasium.spaces.flatten`` and scaled with the bounds of the
union of all agents' spaces) and a ``Box(-1, 1)`` action decoded field by field. A policy sees only
its own agent's spec, so the union bounds cannot be recomputed at run time: they are stored in the
model file beside the network (`FlatMeta`, a JSON member ``swarmcontrol_rl.json`` of the SB3 zip).
`save_model` writes that file; `RLPolicy` reads it, checks that the env has the same layout, and

* flattens an observation exactly as ``FlatParallelEnv.flatten_observation`` does (same function,
  same bounds);
* predicts deterministically (the mean of a Gaussian policy, the actor's output for SAC/TD3);
* decodes with ``FlatParallelEnv.decode_action`` itself, run on a spaces-only view of the agent's
  spec (decoding needs only the agent's action space and the layout).

A MAPPO/IPPO checkpoint (``.pt``, `experiments.rl.mappo`) acts in the RL view instead:
``RLPolicy(model="run/model.pt")`` returns a `controllers.mappo_policy.MappoPolicy`, so
``make_policies("rl", env, model=path)`` and ``swarmcontrol compare --controllers rl --model PATH``
take either kind of model. An RLlib run or checkpoint folder (`experiments.rl.rllib_train`) acts in the
flat view like an SB3 model: `controllers.rllib_policy` rebuilds its exported actor in plain torch
(no ray needed) and this class flattens and decodes around it.

Nothing here imports torch until a model is loaded, so ``import controllers`` stays torch-free.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from gymnasium import spaces

from controllers.base import Action, Observation, PolicySpec
from swarm_env.files import atomic_path
from swarm_env.wrappers.flat import FlatParallelEnv

META_MEMBER = "swarmcontrol_rl.json"
META_VERSION = 1
SB3_ALGORITHMS = ("A2C", "DDPG", "PPO", "SAC", "TD3")  # the continuous-action ones; DQN needs Discrete actions


@dataclass(frozen=True)
class FlatMeta:
    """What a saved model needs besides its weights to act in the env it was trained in."""

    algo: str
    obs_low: tuple[float, ...]
    obs_span: tuple[float, ...]
    act_dim: int
    num_nodes: int
    num_sessions: int
    message_size: int
    scenario: str = ""
    env_options: dict[str, Any] = field(default_factory=dict)
    version: int = META_VERSION

    @classmethod
    def of(cls, flat_env: FlatParallelEnv, algo: str, env_options: dict[str, Any] | None = None) -> FlatMeta:
        """The meta of a model trained on ``flat_env`` (its normalization bounds and layout)."""
        lay = flat_env.env.layout
        agent = flat_env.possible_agents[0]
        return cls(
            algo=algo, obs_low=tuple(float(x) for x in flat_env._obs_low),
            obs_span=tuple(float(x) for x in flat_env._obs_span),
            act_dim=int(flat_env.action_space(agent).shape[0]), num_nodes=lay.num_nodes,
            num_sessions=lay.num_sessions, message_size=lay.message_size,
            scenario=getattr(flat_env.env.scenario, "name", ""), env_options=dict(env_options or {}),
        )

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str = "meta") -> FlatMeta:
        """The meta stored as ``asdict(meta)``; a missing or unknown field raises naming it (``where.field``)."""
        fields = cls.__dataclass_fields__
        for key in raw:
            if key not in fields:
                raise ValueError(f"{where}.{key}: unknown field; allowed: {', '.join(fields)}")
        for key in ("algo", "obs_low", "obs_span", "act_dim", "num_nodes", "num_sessions", "message_size"):
            if key not in raw:
                raise ValueError(f"{where}.{key}: missing; allowed: a meta written by FlatMeta.of")
        if len(raw["obs_low"]) != len(raw["obs_span"]):
            raise ValueError(f"{where}.obs_span: {len(raw['obs_span'])} values; allowed: {len(raw['obs_low'])}, "
                             "one per obs_low")
        return cls(**{**raw, "obs_low": tuple(raw["obs_low"]), "obs_span": tuple(raw["obs_span"])})

    @property
    def obs_dim(self) -> int:
        return len(self.obs_low)


def algorithm_class(name: str) -> type:
    """The SB3 (or sb3-contrib, where installed) algorithm class called ``name`` (case-insensitive)."""
    import stable_baselines3

    key = str(name).upper()
    modules: list[Any] = [stable_baselines3]
    try:
        import sb3_contrib

        modules.append(sb3_contrib)
    except ImportError:
        pass
    for module in modules:
        for attr in dir(module):
            if attr.upper() == key and isinstance(getattr(module, attr), type):
                return getattr(module, attr)
    allowed = [a for m in modules for a in dir(m) if a.isupper() and isinstance(getattr(m, a), type)]
    raise ValueError(f"algo: got {name!r}; allowed: {', '.join(sorted(allowed))} (continuous actions: "
                     f"{', '.join(SB3_ALGORITHMS)})")


def save_model(model: Any, path: str | Path, meta: FlatMeta) -> Path:
    """Save ``model`` with its `FlatMeta` as one zip at ``path`` (``.zip`` added), atomically."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    with atomic_path(path, suffix=".zip") as tmp:  # SB3 appends .zip to a name without it
        model.save(str(tmp))
        with zipfile.ZipFile(tmp, "a") as archive:
            archive.writestr(META_MEMBER, json.dumps(asdict(meta)))
    return path


def load_meta(path: str | Path) -> FlatMeta:
    """The `FlatMeta` stored in a model zip written by `save_model` (or beside an RLlib checkpoint)."""
    path = Path(path)
    if path.is_dir():
        from controllers.rllib_policy import load_rllib

        return load_rllib(path)[1]
    if not path.is_file():
        raise FileNotFoundError(f"model: no file {str(path)!r}; allowed: a zip written by controllers.rl_policy."
                                "save_model (e.g. by `python -m experiments.train`)")
    with zipfile.ZipFile(path) as archive:
        if META_MEMBER not in archive.namelist():
            raise ValueError(f"model: {str(path)!r} has no {META_MEMBER}; allowed: a zip written by "
                             "controllers.rl_policy.save_model (a bare SB3 zip lacks the observation bounds)")
        raw = json.loads(archive.read(META_MEMBER))
    return FlatMeta.from_dict(raw, f"model {META_MEMBER}")


_CACHE: dict[tuple[str, float], tuple[Any, FlatMeta]] = {}


def load_model(path: str | Path, device: str = "cpu") -> tuple[Any, FlatMeta]:
    """Load a model zip (cached by path and modification time: every agent shares one network).

    A folder is an RLlib run or checkpoint (`controllers.rllib_policy.load_rllib`, no ray needed).
    """
    path = Path(path).resolve()
    if path.is_dir():
        from controllers.rllib_policy import load_rllib

        return load_rllib(path)
    meta = load_meta(path)
    key = (str(path), path.stat().st_mtime)
    if key not in _CACHE:
        _CACHE[key] = (algorithm_class(meta.algo).load(str(path), device=device), meta)
    return _CACHE[key]


def flatten_observation(space: spaces.Dict, observation: Observation, meta: FlatMeta) -> np.ndarray:
    """``FlatParallelEnv.flatten_observation`` with the bounds stored in ``meta``."""
    low, span = np.asarray(meta.obs_low), np.asarray(meta.obs_span)
    vec = spaces.flatten(space, observation).astype(np.float64)
    if vec.shape != low.shape:
        raise ValueError(f"observation: flattens to {vec.shape[0]} values; allowed: {low.shape[0]} as in training "
                         f"(scenario {meta.scenario!r}, options {meta.env_options})")
    return np.clip(2.0 * (vec - low) / span - 1.0, -1.0, 1.0).astype(np.float32)


def action_decoder(spec: PolicySpec) -> FlatParallelEnv:
    """A `FlatParallelEnv` over a spaces-only view of one agent: its ``decode_action`` is the env's."""
    view = SimpleNamespace(
        metadata={}, render_mode=None, possible_agents=[spec.agent],
        layout=SimpleNamespace(num_nodes=spec.num_nodes, num_sessions=spec.num_sessions,
                               message_size=spec.message_size),
        observation_space=lambda agent: spec.observation_space, action_space=lambda agent: spec.action_space,
    )
    return FlatParallelEnv(view)  # type: ignore[arg-type]


class RLPolicy:
    """One agent driven by a saved SB3 model (see the module docstring).

    ``model`` is the path of a zip written by `save_model` (or an RLlib run/checkpoint folder), or a
    loaded SB3 model together with its ``meta``. Inference is deterministic: the same observation
    always gives the same action.
    """

    scheme = "rl"

    def __new__(cls, model: str | Path | Any = None, meta: Any = None, device: str = "cpu") -> Any:
        from controllers.mappo_policy import MappoMeta, MappoPolicy, is_mappo_model

        if isinstance(model, str | Path) and is_mappo_model(model):
            return MappoPolicy(model)
        if isinstance(meta, MappoMeta):
            return MappoPolicy(model, meta=meta)
        return super().__new__(cls)

    def __init__(self, model: str | Path | Any, meta: FlatMeta | None = None, device: str = "cpu") -> None:
        if isinstance(model, str | Path):
            self.model, self.meta = load_model(model, device=device)
        else:
            if meta is None:
                raise ValueError("meta: got None; allowed: the FlatMeta of the model (FlatMeta.of(flat_env, algo)) "
                                 "when passing a model object instead of a path")
            self.model, self.meta = model, meta

    def reset(self, agent: str, spec: PolicySpec) -> None:
        meta = self.meta
        got = (spec.num_nodes, spec.num_sessions, spec.message_size)
        want = (meta.num_nodes, meta.num_sessions, meta.message_size)
        if got != want:
            raise ValueError(f"env: (num_nodes, num_sessions, message_size) = {got}; allowed: {want}, the layout the "
                             f"model was trained on (scenario {meta.scenario!r}, options {meta.env_options})")
        self.agent, self.spec = agent, spec
        self._decoder = action_decoder(spec)
        act_dim = self._decoder.action_space(agent).shape[0]
        if act_dim != meta.act_dim:
            raise ValueError(f"env: flat action of {act_dim} values; allowed: {meta.act_dim} as in training")

    def flat_observation(self, observation: Observation) -> np.ndarray:
        return flatten_observation(self.spec.observation_space, observation, self.meta)

    def flat_action(self, observation: Observation) -> np.ndarray:
        """The model's deterministic action in the flat ``Box(-1, 1)``."""
        action, _ = self.model.predict(self.flat_observation(observation), deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(-1)

    def act(self, observation: Observation) -> Action:
        return self._decoder.decode_action(self.agent, self.flat_action(observation))
