"""Train one shared SB3 policy for all agents: config, warm start, periodic evaluation, checkpoints, resume.

Output folder (``out``)::

    config.json            the TrainConfig (resume reads it back)
    baselines.json         the baselines' results on the evaluation seeds (computed once)
    bc.json                behaviour-cloning report (with --bc-episodes)
    tb/<algo>_1/           TensorBoard event files (SB3 logger; eval/* scalars beside the losses)
    progress.csv           the same scalars as CSV
    eval.jsonl             one line per periodic evaluation
    checkpoints/model_<timesteps>.zip
    model.zip              the final model (load with controllers.rl_policy.RLPolicy)
    summary.json           final evaluation of the model beside the baselines

Timesteps are SB3's: one per agent per env step (each agent is one row of the shared batch).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from controllers.rl_policy import FlatMeta, algorithm_class, save_model
from experiments.rl.device import check_device
from experiments.rl.envs import EnvSpec, make_vec_env
from swarm_env.files import atomic_write_text

DEFAULT_EVAL_SCHEMES = ("random", "no_control", "best_response", "swarmcontrol", "jotp")
PPO_DEFAULTS: dict[str, Any] = {"n_steps": 128, "batch_size": 256, "n_epochs": 5, "learning_rate": 3e-4}


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved as ``config.json``)."""

    env: EnvSpec = field(default_factory=EnvSpec)
    algo: str = "PPO"
    timesteps: int = 20_000
    seed: int = 0
    out: str = "runs/rl"
    num_envs: int = 2
    num_cpus: int = 1
    eval_every: int = 0  # 0: evaluate only at the end
    eval_seeds: tuple[int, ...] = (100, 101, 102)
    eval_schemes: tuple[str, ...] = DEFAULT_EVAL_SCHEMES
    checkpoint_every: int = 0  # 0: only the final checkpoint
    bc_episodes: int = 0
    bc_epochs: int = 100
    bc_teacher: str = "swarmcontrol"
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    torch_threads: int = 1
    device: str = "cpu"

    def __post_init__(self) -> None:
        for name in ("timesteps", "num_envs", "num_cpus", "torch_threads", "bc_epochs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: got {value!r}; allowed: an integer >= 1")
        for name in ("eval_every", "checkpoint_every", "bc_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ValueError(f"{name}: got {value!r}; allowed: an integer >= 0 (0 = off)")
        if not self.eval_seeds:
            raise ValueError("eval_seeds: got (); allowed: at least one seed")
        for name, seeds in (("seed", (self.seed,)), ("eval_seeds", self.eval_seeds)):
            bad = [s for s in seeds if not isinstance(s, int) or s < 0]
            if bad:  # numpy would fail on them only after the run folder was written
                raise ValueError(f"{name}: got {bad[0]!r}; allowed: integers >= 0 (random seeds are non-negative)")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> TrainConfig:
        raw = dict(raw)
        raw["env"] = EnvSpec(**raw["env"])
        raw["eval_seeds"] = tuple(raw["eval_seeds"])
        raw["eval_schemes"] = tuple(raw["eval_schemes"])
        return cls(**raw)

    def algo_options(self) -> dict[str, Any]:
        base = dict(PPO_DEFAULTS) if self.algo.upper() == "PPO" else {}
        return {**base, **self.algo_kwargs}


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (a temp file in the same folder, then rename)."""
    atomic_write_text(path, json.dumps(data, indent=2))


@dataclass
class TrainResult:
    """Where the run left its model and what the final evaluation measured."""

    model_path: Path
    timesteps: int
    results: dict[str, Any]
    resumed_from: Path | None = None
    bc: dict[str, Any] | None = None


def build_model(config: TrainConfig, vec_env: Any) -> Any:
    """A fresh SB3 model of ``config.algo`` on ``vec_env`` (its logger is set by `configure_logging`)."""
    cls = algorithm_class(config.algo)
    options = config.algo_options()
    device = check_device(str(options.pop("device", config.device)))  # --algo-kwargs '{"device": ...}' too
    return cls("MlpPolicy", vec_env, seed=config.seed, verbose=0, device=device, **options)


def configure_logging(model: Any, config: TrainConfig, reset_num_timesteps: bool) -> None:
    """TensorBoard + CSV logs (SB3's ``configure``); the tb run folder continues on resume.

    SB3's CSV writer truncates ``progress.csv``, so on resume the earlier part is kept as
    ``progress.until_<timesteps>.csv`` first.
    """
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import get_latest_run_id

    tb_root = Path(config.out) / "tb"
    name = config.algo.upper()
    run_id = get_latest_run_id(str(tb_root), name) + (1 if reset_num_timesteps else 0)
    folder = tb_root / f"{name}_{max(run_id, 1)}"
    csv = folder / "progress.csv"
    if not reset_num_timesteps and csv.is_file():
        csv.replace(folder / f"progress.until_{int(model.num_timesteps)}.csv")
    formats = ["csv", "tensorboard"]
    logger = configure(str(folder), formats)
    model.set_logger(logger)


def _meta(config: TrainConfig) -> FlatMeta:
    flat = config.env.make_flat()
    try:
        return FlatMeta.of(flat, config.algo.upper(), {"physics": config.env.physics, **config.env.env_options()})
    finally:
        flat.close()


def _baselines(config: TrainConfig, progress: bool) -> dict[str, Any]:
    from experiments.rl.evaluation import SchemeResult, evaluate

    path = Path(config.out) / "baselines.json"
    schemes = [s for s in config.eval_schemes if s != "rl"]
    if path.is_file():
        raw = json.loads(path.read_text())
        same = raw.get("seeds") == list(config.eval_seeds) and raw.get("env") == config.env.to_dict()
        if same and set(schemes) <= set(raw["results"]):
            return {s: SchemeResult(s, tuple(r["seeds"]), tuple(r["returns"]), tuple(r["throughput_bps"]))
                    for s, r in raw["results"].items() if s in schemes}
    results = evaluate(config.env, schemes, config.eval_seeds, progress=progress)
    write_json(path, {"seeds": list(config.eval_seeds), "env": config.env.to_dict(),
                      "results": {s: r.to_dict() for s, r in results.items()}})
    return results


def train(config: TrainConfig, resume: bool = False, progress: bool = True) -> TrainResult:
    """Train (or resume) per ``config``; returns the final model path and evaluation."""
    import torch

    from experiments.rl.bc import collect, fit
    from experiments.rl.callbacks import CheckpointCallback, EvalCallback
    from experiments.rl.checkpoints import latest_checkpoint, save_checkpoint
    from experiments.rl.evaluation import evaluate, format_table

    torch.set_num_threads(config.torch_threads)  # the machine's cores are shared with the env workers
    out = Path(config.out)
    if not resume and latest_checkpoint(out) is not None:
        raise ValueError(f"out: {str(out)!r} already holds a run ({latest_checkpoint(out)}); allowed: --resume "
                         "to continue it, or another (empty) folder")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", config.to_dict())
    meta = _meta(config)
    from stable_baselines3.common.vec_env import VecMonitor

    # VecMonitor: per-agent episode returns of the (stochastic) rollouts -> rollout/ep_rew_mean in the logs
    vec_env = VecMonitor(make_vec_env(config.env, config.num_envs, config.num_cpus, seed=config.seed))
    bc_report: dict[str, Any] | None = None
    start = latest_checkpoint(out) if resume else None
    try:
        if start is not None:
            model = algorithm_class(config.algo).load(str(start), env=vec_env, device=check_device(config.device))
            replay = start.with_suffix(".replay.pkl")
            if replay.is_file() and hasattr(model, "load_replay_buffer"):
                model.load_replay_buffer(str(replay))
            if progress:
                print(f"resuming from {start} at {model.num_timesteps} timesteps")
        else:
            if resume and progress:
                print(f"resume: no checkpoint under {out / 'checkpoints'}; starting a fresh run")
            model = build_model(config, vec_env)
            if config.bc_episodes:
                seeds = [config.seed * 1000 + 500 + k for k in range(config.bc_episodes)]
                gamma = float(getattr(model, "gamma", 0.99))
                demos = collect(config.env, seeds, teacher=config.bc_teacher, gamma=gamma, progress=progress)
                report = fit(model, demos, epochs=config.bc_epochs, seed=config.seed, progress=progress)
                bc_report = {**asdict(report), "teacher": config.bc_teacher, "seeds": seeds}
                write_json(out / "bc.json", bc_report)
        configure_logging(model, config, reset_num_timesteps=start is None)
        baselines = _baselines(config, progress)
        callbacks = [CheckpointCallback(out, meta, config.checkpoint_every)]
        if config.eval_every:
            callbacks.append(EvalCallback(config.env, meta, config.eval_seeds, config.eval_every, baselines,
                                          out / "eval.jsonl"))
        remaining = config.timesteps - model.num_timesteps
        if remaining > 0:
            try:
                model.learn(remaining, callback=callbacks, reset_num_timesteps=start is None,
                            progress_bar=False, tb_log_name=config.algo.upper())
            except KeyboardInterrupt:
                path = save_checkpoint(model, out, meta)
                print(f"interrupted: checkpoint {path}; continue with --resume")
                raise
        save_checkpoint(model, out, meta)
        model_path = save_model(model, out / "model.zip", meta)
    finally:
        vec_env.close()
    final = evaluate(config.env, ["rl"], config.eval_seeds, model=str(model_path))
    results = {**baselines, **final}
    summary = {"timesteps": int(model.num_timesteps), "seeds": list(config.eval_seeds),
               "results": {s: r.to_dict() for s, r in results.items()}, "bc": bc_report,
               "resumed_from": None if start is None else str(start)}
    write_json(out / "summary.json", summary)
    if progress:
        print(format_table(results))
    return TrainResult(model_path, int(model.num_timesteps), summary["results"], start, bc_report)
