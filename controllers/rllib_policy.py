"""An RLlib PPO checkpoint (`experiments.rl.rllib_train`) as the ``rl`` controller, without ray.

RLlib's checkpoint needs ray (and RLlib's gymnasium pin) to load, so at save time the trainer also
writes ``swarmcontrol_policy.pt`` into the checkpoint folder (`experiments.rl.rllib_export`): the
shared RLModule's actor path (encoder, then policy head) as plain Linear layers and activations,
and the `FlatMeta` of the flat view it trained on (normalization bounds, layout). Here that file
becomes a small torch ``Sequential``; `RLlibActor.predict` returns the mean of the diagonal
Gaussian (the first ``act_dim`` distribution inputs), which is RLlib's deterministic action, and
`controllers.rl_policy.RLPolicy` flattens observations and decodes actions exactly as for an SB3 model.

``model`` may name the run folder (holding ``rllib_checkpoint/``) or the checkpoint folder itself.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from controllers.rl_policy import FlatMeta

FORMAT = "swarmcontrol-rllib"
FORMAT_VERSION = 1
EXPORT_FILE = "swarmcontrol_policy.pt"
CHECKPOINT_DIR = "rllib_checkpoint"  # what train_rllib names RLlib's checkpoint inside its --out folder
RLLIB_MARKER = "rllib_checkpoint.json"  # what RLlib writes into every checkpoint folder
ACTIVATIONS = ("tanh", "relu", "silu", "elu", "sigmoid")
RAY_COMMAND = "python -m experiments.rl.ray_venv create"


def is_rllib_model(path: str | Path) -> bool:
    """Whether ``path`` names an RLlib model (a folder; its content is checked at load)."""
    return Path(path).is_dir()


def checkpoint_folder(path: str | Path) -> Path:
    """The checkpoint folder that ``path`` (a run folder or the checkpoint itself) names, checked."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"model: no folder {str(path)!r}; allowed: an RLlib run folder written by "
                                "`python -m experiments.train --engine rllib --out DIR` or its rllib_checkpoint/")
    if (path / CHECKPOINT_DIR).is_dir() and not (path / EXPORT_FILE).exists():
        path = path / CHECKPOINT_DIR
    if (path / EXPORT_FILE).is_file():
        return path
    if (path / RLLIB_MARKER).is_file():
        raise ValueError(f"model: {str(path)!r} is an RLlib checkpoint without {EXPORT_FILE}; allowed: one saved by "
                         "experiments.rl.rllib_train, or export it in the Ray venv (`python -m "
                         f"experiments.rl.rllib_export {path}`; create the venv with `{RAY_COMMAND}`)")
    raise ValueError(f"model: {str(path)!r} is a folder but not an RLlib checkpoint (no {EXPORT_FILE}, "
                     f"{RLLIB_MARKER} or {CHECKPOINT_DIR}/); allowed: a run folder of `python -m experiments.train "
                     "--engine rllib`, its rllib_checkpoint/, a model.zip (SB3) or a model.pt (MAPPO)")


def read_export(path: str | Path) -> dict[str, Any]:
    """The export file's contents, checked field by field (a ValueError names the field)."""
    import torch

    data = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"model.format: {str(path)!r} is not a {FORMAT} file; allowed: one written by "
                         "experiments.rl.rllib_export")
    if data.get("version") != FORMAT_VERSION:
        raise ValueError(f"model.version: got {data.get('version')!r}; allowed: {FORMAT_VERSION}")
    for key in ("meta", "layers", "act_dim"):
        if key not in data:
            raise ValueError(f"model.{key}: missing in {str(path)!r}; allowed: a file written by "
                             "experiments.rl.rllib_export")
    return data


def build_network(layers: list[dict[str, Any]], obs_dim: int, act_dim: int) -> Any:
    """The plain-torch ``Sequential`` of the exported layers, checked against the flat view's sizes."""
    import torch

    modules: list[torch.nn.Module] = []
    width = obs_dim
    for i, layer in enumerate(layers):
        kind = layer.get("kind")
        if kind == "linear":
            weight, bias = layer["weight"], layer["bias"]
            if weight.ndim != 2 or weight.shape[1] != width or bias.shape != (weight.shape[0],):
                raise ValueError(f"model.layers[{i}]: a linear layer of weight {tuple(weight.shape)} and bias "
                                 f"{tuple(bias.shape)}; allowed: weight (out, {width}) and bias (out,)")
            linear = torch.nn.Linear(weight.shape[1], weight.shape[0])
            with torch.no_grad():
                linear.weight.copy_(weight)
                linear.bias.copy_(bias)
            modules.append(linear)
            width = weight.shape[0]
        elif kind in ACTIVATIONS:
            modules.append({"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "silu": torch.nn.SiLU,
                            "elu": torch.nn.ELU, "sigmoid": torch.nn.Sigmoid}[kind]())
        else:
            raise ValueError(f"model.layers[{i}].kind: got {kind!r}; allowed: linear, {', '.join(ACTIVATIONS)}")
    if width not in (act_dim, 2 * act_dim):
        raise ValueError(f"model.layers: the network ends in {width} outputs; allowed: {act_dim} (the mean) or "
                         f"{2 * act_dim} (mean and log std) for the flat action of {act_dim} values")
    return torch.nn.Sequential(*modules).eval()


class RLlibActor:
    """The exported actor with SB3's ``predict`` signature: deterministic = the Gaussian's mean, clipped."""

    def __init__(self, network: Any, act_dim: int) -> None:
        self.network, self.act_dim = network, int(act_dim)

    def action_dist_inputs(self, obs: np.ndarray) -> np.ndarray:
        """What RLlib's ``forward_inference`` returns as ``action_dist_inputs`` for a batch of observations."""
        import torch

        with torch.no_grad():
            return self.network(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy()

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        if not deterministic:
            raise ValueError("deterministic: got False; allowed: True (the exported actor keeps only the mean)")
        single = np.asarray(obs).ndim == 1
        batch = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        mean = self.action_dist_inputs(batch)[:, : self.act_dim]
        action = np.clip(mean, -1.0, 1.0)  # the flat Box(-1, 1): RLlib's unsquash is the identity after its clip
        return (action[0] if single else action), None


_CACHE: dict[tuple[str, float], tuple[RLlibActor, FlatMeta]] = {}


def load_rllib(path: str | Path) -> tuple[RLlibActor, FlatMeta]:
    """(the actor, its `FlatMeta`) of an RLlib run or checkpoint folder, cached by file and modification time."""
    file = (checkpoint_folder(path) / EXPORT_FILE).resolve()
    key = (str(file), file.stat().st_mtime)
    if key not in _CACHE:
        data = read_export(file)
        meta = FlatMeta.from_dict(json.loads(data["meta"]), "model.meta")
        act_dim = int(data["act_dim"])
        if act_dim != meta.act_dim:
            raise ValueError(f"model.act_dim: got {act_dim}; allowed: {meta.act_dim} (model.meta.act_dim)")
        _CACHE[key] = (RLlibActor(build_network(list(data["layers"]), meta.obs_dim, act_dim), act_dim), meta)
    return _CACHE[key]
