"""A MAPPO/IPPO checkpoint (`experiments.rl.mappo`) as the ``rl`` controller: one shared actor, every node.

The checkpoint (``model.pt``, a torch file of plain tensors and numbers) holds the actor's weights
and shape, the `RLLayout` it was built for (``layout.to_dict()``) and the RL-view options that
decode its actions (step sizes, dead zone). At reset the env's layout (from the agent's spec) is
checked with `check_compatible`, which raises a `LayoutError` naming the field that differs; a
layout fits every scenario with the same slot counts, message size and sub-band action, so a
toy-trained policy runs on s3 unchanged.

Each step the policy sees only its own Dict observation (received messages included): it builds
the local RL observation with `controllers.rl_local.LocalRLView`, takes the actor's mean
continuous action and the argmax of each masked categorical, and maps that back to a Dict action.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import Action, Observation, PolicySpec
from controllers.rl_local import LocalRLView, layout_of
from swarm_env.wrappers.rl_layout import RLLayout, check_compatible

FORMAT = "swarmcontrol-mappo"
FORMAT_VERSION = 1
MODEL_SUFFIX = ".pt"


@dataclass(frozen=True)
class MappoMeta:
    """What a MAPPO model needs besides its weights to act (``message_size``: what experiments read)."""

    algo: str
    layout: RLLayout
    rl_options: dict[str, Any]
    deadzone: float
    actor_shape: dict[str, Any]
    scenario: str = ""
    timesteps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def message_size(self) -> int:
        return self.layout.message_size


def is_mappo_model(path: str | Path) -> bool:
    """Whether ``path`` names a MAPPO checkpoint (by its suffix; the content is checked at load)."""
    return Path(path).suffix == MODEL_SUFFIX


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint's contents, checked to be a MAPPO checkpoint of this format."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model: no file {str(path)!r}; allowed: a model.pt written by "
                                "`python -m experiments.train --algo mappo|ippo --view rl`")
    data = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"model: {str(path)!r} is not a {FORMAT} checkpoint; allowed: a model.pt written by "
                         "experiments.rl.mappo")
    if data.get("version") != FORMAT_VERSION:
        raise ValueError(f"model.version: got {data.get('version')!r}; allowed: {FORMAT_VERSION}")
    return data


REQUIRED = ("algo", "layout", "rl_options", "deadzone", "actor_shape", "actor")
ACTOR_SHAPE_FIELDS = ("obs_size", "continuous_size", "hop_entries", "hop_choices", "band_choices", "hidden",
                      "layers", "log_std_init", "keep_bias")


def meta_of(data: dict[str, Any]) -> MappoMeta:
    """The checkpoint's meta, checked: a missing or inconsistent field raises a ValueError naming it."""
    for key in REQUIRED:
        if key not in data:
            raise ValueError(f"model.{key}: missing; allowed: a checkpoint written by experiments.rl.mappo")
    layout = RLLayout.from_dict(data["layout"])
    shape = dict(data["actor_shape"])
    if sorted(shape) != sorted(ACTOR_SHAPE_FIELDS):
        raise ValueError(f"model.actor_shape: keys {sorted(shape)}; allowed: {sorted(ACTOR_SHAPE_FIELDS)}")
    want = {"obs_size": layout.observation_size, "continuous_size": layout.continuous_size,
            "hop_entries": layout.session_slots, "hop_choices": layout.neighbor_slots + 1,
            "band_choices": layout.sub_band_choices}
    for key, value in want.items():
        if shape[key] != value:
            raise ValueError(f"model.actor_shape.{key}: got {shape[key]!r}; allowed: {value!r} (what model.layout "
                             f"{layout.to_dict()} implies)")
    options = dict(data["rl_options"])
    for key in ("power_step_db", "rate_step_octaves"):
        if key not in options:
            raise ValueError(f"model.rl_options.{key}: missing; allowed: the RL view's step size it was trained with")
    return MappoMeta(algo=str(data["algo"]), layout=layout, rl_options=options, deadzone=float(data["deadzone"]),
                     actor_shape=shape, scenario=str(data.get("scenario", "")),
                     timesteps=int(data.get("timesteps", 0)))


_CACHE: dict[tuple[str, float], tuple[Any, MappoMeta]] = {}


def load_actor(path: str | Path) -> tuple[Any, MappoMeta]:
    """(the actor in eval mode, its meta), cached by path and modification time (one network for all)."""
    from controllers.mappo_actor import Actor, ActorShape

    path = Path(path).resolve()
    key = (str(path), path.stat().st_mtime if path.is_file() else 0.0)
    if key not in _CACHE:
        data = read_checkpoint(path)
        meta = meta_of(data)
        actor = Actor(ActorShape(**meta.actor_shape))
        actor.load_state_dict(data["actor"])
        actor.eval()
        _CACHE[key] = (actor, meta)
    return _CACHE[key]


class MappoPolicy:
    """One agent driven by a MAPPO/IPPO actor (module docstring). Deterministic: mean and argmax."""

    scheme = "rl"

    def __init__(self, model: str | Path | Any, meta: MappoMeta | None = None) -> None:
        if isinstance(model, str | Path):
            self.actor, self.meta = load_actor(model)
        else:
            if meta is None:
                raise ValueError("meta: got None; allowed: the MappoMeta of the actor when passing an actor object")
            self.actor, self.meta = model, meta

    def reset(self, agent: str, spec: PolicySpec) -> None:
        lay = self.meta.layout
        check_compatible(lay, layout_of(spec, lay.neighbor_slots, lay.session_slots))
        opts = self.meta.rl_options
        self.view = LocalRLView(spec, lay, float(opts["power_step_db"]), float(opts["rate_step_octaves"]),
                                str(opts.get("messages", "on")))

    def rl_action(self, observation: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(env continuous action, discrete action, the local mask) for this observation."""
        import torch

        from controllers.mappo_actor import env_continuous

        vec, mask = self.view.observe(observation)
        cont, disc, _ = self.actor.act(torch.as_tensor(vec[None]), torch.as_tensor(mask[None]), deterministic=True)
        return env_continuous(cont.numpy()[0], self.meta.layout, self.meta.deadzone), disc.numpy()[0], mask

    def act(self, observation: Observation) -> Action:
        cont, disc, mask = self.rl_action(observation)
        return self.view.dict_action(observation, cont, disc, mask)
