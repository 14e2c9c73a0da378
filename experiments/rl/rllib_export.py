"""Export an RLlib PPO module's actor beside its checkpoint, so the ``rl`` controller runs it without ray.

`export_module` walks the shared RLModule's actor path (its actor encoder, then the policy head ``pi``)
and writes each Linear layer's weights and each activation's name, plus the `FlatMeta` of the flat
view (`controllers.rllib_policy` reads the file). It then rebuilds that network in plain torch and
checks it against the module's own ``forward_inference`` on sample observations; a layer it does not
know or a mismatch raises instead of writing a file that would act differently.

For a checkpoint saved without the file (an older run): in the Ray venv,
``python -m experiments.rl.rllib_export RUN_OR_CHECKPOINT`` (the env is read from ``rllib.json``
beside the checkpoint, or given with ``--scenario``/``--message-size``/``--periods``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from controllers.rl_policy import FlatMeta
from controllers.rllib_policy import (
    CHECKPOINT_DIR,
    EXPORT_FILE,
    FORMAT,
    FORMAT_VERSION,
    RLLIB_MARKER,
    RLlibActor,
    build_network,
)
from experiments.rl.envs import EnvSpec
from swarm_env.files import atomic_path

ALGO = "rllib:PPO"
TOLERANCE = 1e-6
CHECK_SAMPLES = 64
MODULE_PATH = ("learner_group", "learner", "rl_module")  # where RLlib stores the modules in a checkpoint


def _actor_parts(module: Any) -> list[Any]:
    encoder = module.encoder
    actor = getattr(encoder, "actor_encoder", None)  # separate actor/critic encoders (vf_share_layers=False)
    if actor is None:
        actor = getattr(encoder, "encoder", None)  # one shared encoder
    if actor is None or not hasattr(module, "pi"):
        raise ValueError(f"module: {type(module).__name__} has no actor encoder and pi head; allowed: RLlib's "
                         "default PPO torch module (an MLP encoder and head)")
    return [actor, module.pi]


def actor_layers(module: Any) -> list[dict[str, Any]]:
    """The actor path's leaf layers in forward order: ``{"kind": "linear", "weight", "bias"}`` or an activation."""
    import torch

    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu", torch.nn.SiLU: "silu", torch.nn.ELU: "elu",
             torch.nn.Sigmoid: "sigmoid"}
    layers: list[dict[str, Any]] = []
    for part in _actor_parts(module):
        for name, layer in part.named_modules():
            if list(layer.children()):
                continue
            if isinstance(layer, torch.nn.Linear):
                bias = layer.bias if layer.bias is not None else torch.zeros(layer.out_features)
                layers.append({"kind": "linear", "weight": layer.weight.detach().cpu().clone(),
                               "bias": bias.detach().cpu().clone()})
            elif type(layer) in names:
                layers.append({"kind": names[type(layer)]})
            elif not isinstance(layer, torch.nn.Identity):
                raise ValueError(f"module.{name}: {type(layer).__name__} layers cannot be exported; allowed: Linear, "
                                 f"{', '.join(t.__name__ for t in names)}")
    return layers


def module_dist_inputs(module: Any, obs: np.ndarray) -> np.ndarray:
    """RLlib's own ``forward_inference`` ``action_dist_inputs`` for a batch of flat observations."""
    import torch
    from ray.rllib.core.columns import Columns

    with torch.no_grad():
        out = module.forward_inference({Columns.OBS: torch.as_tensor(np.asarray(obs, dtype=np.float32))})
    return out[Columns.ACTION_DIST_INPUTS].detach().cpu().numpy()


def sample_observations(meta: FlatMeta, count: int = CHECK_SAMPLES, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.vstack([np.zeros((1, meta.obs_dim)), rng.uniform(-1.0, 1.0, (count - 1, meta.obs_dim))]).astype(
        np.float32)


def deterministic_actions(module: Any, dist_inputs: np.ndarray) -> np.ndarray:
    """RLlib's deterministic action for these distribution inputs (its inference distribution's mode)."""
    import torch

    dist = module.get_inference_action_dist_cls().from_logits(torch.as_tensor(dist_inputs))
    return dist.to_deterministic().sample().detach().cpu().numpy()


def export_module(module: Any, meta: FlatMeta, folder: str | Path) -> Path:
    """Write ``folder/swarmcontrol_policy.pt`` for ``module`` after checking it acts as the module does.

    Checked on sample observations: the rebuilt network's outputs against ``forward_inference``, and
    its first ``act_dim`` outputs (what `RLlibActor` acts with) against RLlib's deterministic action.
    """
    import ray

    layers = actor_layers(module)
    actor = RLlibActor(build_network(layers, meta.obs_dim, meta.act_dim), meta.act_dim)
    obs = sample_observations(meta)
    theirs = module_dist_inputs(module, obs)
    gap = float(np.max(np.abs(actor.action_dist_inputs(obs) - theirs)))
    if not gap <= TOLERANCE:
        raise ValueError(f"module: the exported actor differs from RLlib's forward_inference by {gap:.3g}; allowed: "
                         f"<= {TOLERANCE} (the module is not a plain MLP actor)")
    mode = deterministic_actions(module, theirs)
    if mode.shape != (len(obs), meta.act_dim) or not np.allclose(mode, theirs[:, : meta.act_dim], atol=TOLERANCE):
        dist = module.get_inference_action_dist_cls().__name__
        raise ValueError(f"module: its {dist}'s deterministic action is not the first {meta.act_dim} distribution "
                         "inputs; allowed: a diagonal Gaussian (TorchDiagGaussian) over the flat action")
    return write_export(layers, meta, folder, ray_version=ray.__version__, module_class=type(module).__name__,
                        distribution=module.get_inference_action_dist_cls().__name__)


def write_export(layers: list[dict[str, Any]], meta: FlatMeta, folder: str | Path, **info: str) -> Path:
    """Write the export file (plain tensors, strings and numbers: loads with ``weights_only=True``)."""
    import torch

    path = Path(folder) / EXPORT_FILE
    data = {"format": FORMAT, "version": FORMAT_VERSION, "meta": json.dumps(asdict(meta)), "layers": layers,
            "act_dim": meta.act_dim, **info}
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(data, tmp)
    return path


def flat_meta(env_spec: EnvSpec) -> FlatMeta:
    """The `FlatMeta` of the flat view RLlib trained on (`experiments.rl.rllib_train.make_rllib_env`)."""
    flat = env_spec.make_flat()
    try:
        return FlatMeta.of(flat, ALGO, env_options={"physics": env_spec.physics, **env_spec.env_options()})
    finally:
        flat.close()


def export_checkpoint(path: str | Path, env_spec: EnvSpec | None = None, policy_id: str = "shared") -> Path:
    """Export the module ``policy_id`` of a saved checkpoint (a run folder or the checkpoint folder)."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    folder = Path(path)
    if (folder / CHECKPOINT_DIR).is_dir():
        folder = folder / CHECKPOINT_DIR
    if not (folder / RLLIB_MARKER).is_file():
        raise ValueError(f"model: {str(folder)!r} has no {RLLIB_MARKER}; allowed: an RLlib checkpoint folder")
    if env_spec is None:
        summary = folder.parent / "rllib.json"
        if not summary.is_file():
            raise ValueError(f"env: no {summary} to read the env from; allowed: pass --scenario, --periods, "
                             "--message-size as in training")
        env_spec = EnvSpec(**json.loads(summary.read_text())["env"])
    module_dir = folder.joinpath(*MODULE_PATH, policy_id)
    if not module_dir.is_dir():
        raise ValueError(f"policy_id: no module {policy_id!r} in {str(folder)!r} (no {module_dir}); allowed: the "
                         "policy trained (experiments.rl.rllib_train.POLICY_ID)")
    return export_module(RLModule.from_checkpoint(str(module_dir)), flat_meta(env_spec), folder)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.rl.rllib_export", description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", help="run folder (with rllib_checkpoint/) or the checkpoint folder")
    p.add_argument("--scenario", help="the env trained on (default: from rllib.json beside the checkpoint)")
    p.add_argument("--periods", type=int, default=60, help="max periods per episode (with --scenario)")
    p.add_argument("--message-size", type=int, default=32, help="floats per message (with --scenario)")
    args = p.parse_args(argv)
    spec = None if args.scenario is None else EnvSpec(args.scenario, max_periods=args.periods,
                                                      message_size=args.message_size)
    try:
        print(export_checkpoint(args.checkpoint, spec))
    except ImportError as err:
        print(f"error: {err.name or err}: not installed; allowed: run this in the Ray venv "
              "(python -m experiments.rl.ray_venv create)", file=sys.stderr)
        return 2
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
