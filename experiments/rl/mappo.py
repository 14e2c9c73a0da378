"""MAPPO and IPPO from scratch on the RL view (``swarm_env.rl_env``): a small torch implementation.

    python -m experiments.train --algo mappo --view rl --from-scratch --scenario toy --timesteps 200000

One actor is shared by all agents (the entity-slot layout makes them interchangeable) and acts on
the local RL observation (`controllers.rl_local`), so the trained model runs unchanged as the
``rl`` controller. The critic differs: MAPPO's sees the global state (``env.state()``, normalized
by a running mean/std) beside the agent's own observation (the agent-specific global state of Yu et
al. 2022), IPPO's only the observation. PPO as usual: GAE(λ) on whole truncated episodes, clipped
surrogate, value loss, an entropy bonus on the categorical heads, advantages normalized per
minibatch, rewards scaled by a running std of the discounted return, gradient-norm clipping, Adam.
Seeded: the same config and seed give the same parameters (one torch thread on CPU).

Output folder::

    config.json                   the MappoConfig
    curve.csv                     per update: timesteps, wall_s, mean episode return, losses, and
                                  eval_geo_mean_kbps (exp(U/S) on the eval seeds) where evaluated
    checkpoints/model_<t>.pt      resumable checkpoints (actor, critic, optimizer, statistics, rng);
                                  model_0.pt is the untrained policy
    model.pt                      the final model (``make_policies("rl", env, model=...)``)
    summary.json                  timesteps, wall time, final evaluation

Timesteps count agent steps, as SB3's do (one per agent per env step).
"""

from __future__ import annotations

import csv
import io
import json
import re
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

import swarm_env
from controllers.mappo_actor import Actor, ActorShape
from controllers.mappo_policy import FORMAT, FORMAT_VERSION, MappoMeta, MappoPolicy, meta_of
from experiments.rl.device import check_device
from experiments.rl.envs import episode_seed
from experiments.rl.mappo_eval import EnvOptions, policy_geo_means
from experiments.rl.mappo_loss import clipped_surrogate, normalize
from experiments.rl.mappo_nets import Critic, RunningNorm
from experiments.rl.mappo_rollout import Rollout, collect, collect_batched, gae
from swarm_env.files import atomic_path, atomic_write_text

ALGOS = ("mappo", "ippo")
RL_VIEW_OPTIONS = ("neighbor_slots", "session_slots", "power_step_db", "rate_step_octaves", "messages")
CURVE_FIELDS = ("update", "timesteps", "env_steps", "wall_s", "mean_episode_return", "policy_loss", "value_loss",
                "entropy", "approx_kl", "clip_fraction", "std_mean", "eval_geo_mean_kbps")
FLOAT_RANGES = (("learning_rate", 1e-8, 1.0), ("gamma", 0.0, 1.0), ("gae_lambda", 0.0, 1.0), ("clip", 1e-3, 10.0),
                ("vf_coef", 0.0, 100.0), ("ent_coef", 0.0, 10.0), ("max_grad_norm", 1e-6, 1e6),
                ("deadzone", 0.0, 0.99), ("max_wall_s", 0.0, 1e9))
_CKPT = re.compile(r"^model_(\d+)\.pt$")


@dataclass(frozen=True)
class MappoConfig:
    """Everything a MAPPO/IPPO run depends on (saved as ``config.json``)."""

    algo: str = "mappo"
    scenario: str = "toy"
    physics: str = "kinematic"
    max_periods: int = 60
    objective: str = "max_log_rate"
    rl_options: dict[str, Any] = field(default_factory=dict)  # rl_env options (slots, steps, message_size)
    timesteps: int = 100_000
    seed: int = 0
    out: str = "runs/mappo/toy_mappo"
    device: str = "cpu"
    num_envs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    epochs: int = 5
    minibatches: int = 4
    vf_coef: float = 0.5
    ent_coef: float = 0.01
    max_grad_norm: float = 0.5
    hidden: int = 128
    log_std_init: float = -1.2
    keep_bias: float = 3.0
    deadzone: float = 0.2
    eval_every: int = 20_000
    eval_seeds: tuple[int, ...] = (100, 101, 102, 103, 104)
    checkpoint_every: int = 50_000
    max_wall_s: float = 0.0  # stop (resumable) once training has taken this long; 0 = no limit
    torch_threads: int = 1
    batched: bool = False  # roll out in one batched env (swarm_env.batched_env, a world per env copy)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo: got {self.algo!r}; allowed: {', '.join(ALGOS)}")
        for name in ("timesteps", "num_envs", "epochs", "minibatches", "torch_threads", "max_periods", "hidden",
                     "eval_every", "checkpoint_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}: got {value!r}; allowed: an integer >= 1")
        for name, low, high in FLOAT_RANGES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
                raise ValueError(f"{name}: got {value!r}; allowed: a number in [{low}, {high}]")
        if not isinstance(self.batched, bool):
            raise ValueError(f"batched: got {self.batched!r}; allowed: true or false")
        if self.batched and self.physics != "kinematic":
            raise ValueError(f"physics: got {self.physics!r} with batched; allowed: 'kinematic'")
        if not isinstance(self.rl_options, dict):
            raise ValueError(f"rl_options: got {self.rl_options!r}; allowed: a dict of swarm_env.rl_env options")
        if any(s in self.eval_seeds for s in self.training_seeds_preview()):
            raise ValueError(f"seed: got {self.seed}; its first training episodes reuse an eval seed")

    def training_seeds_preview(self) -> list[int]:
        return [episode_seed(self.seed, k) for k in range(self.num_envs)]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], source: str = "config") -> MappoConfig:
        """A config from ``raw`` (``config.json``, or the trainer's options); an unknown key raises a
        ValueError naming it as ``<source>.<key>``."""
        known = [f.name for f in fields(cls)]
        for key in raw:
            if key not in known:
                raise ValueError(f"{source}.{key}: unknown MAPPO option; allowed: {', '.join(known)}")
        data = dict(raw)
        if "eval_seeds" in data:
            data["eval_seeds"] = tuple(int(s) for s in data["eval_seeds"])
        return cls(**data)

    def make_env(self) -> Any:
        """The training env: the RL view under the mask a deployed node has (``next_hop_mask="local"``,
        unless ``rl_options`` says otherwise), so the model meets the same mask as the ``rl`` controller."""
        options = {"next_hop_mask": "local", **self.rl_options}
        return swarm_env.rl_env(self.scenario, physics=self.physics, max_periods=self.max_periods,
                                objective=self.objective, **options)

    def make_batched_env(self) -> Any:
        """The training env as one batched env of ``num_envs`` worlds (the same view and options)."""
        options = {"next_hop_mask": "local", **self.rl_options}
        return swarm_env.batched_env(self.scenario, num_worlds=self.num_envs, max_periods=self.max_periods,
                                     objective=self.objective, **options)


class Trainer:
    """MAPPO/IPPO state and one update step; `train` drives it (module docstring)."""

    def __init__(self, config: MappoConfig) -> None:
        self.config = c = config
        self.device = check_device(c.device)
        torch.manual_seed(c.seed)
        self.generator = torch.Generator().manual_seed(c.seed)
        # the batched world replaces the copies; one single env still gives the layout and the state size
        self.batched_env = c.make_batched_env() if c.batched else None
        self.envs = [c.make_env() for _ in range(1 if c.batched else c.num_envs)]
        env = self.envs[0]
        self.layout = env.layout
        self.agents = list(env.possible_agents)
        self.shape = ActorShape.of(self.layout, hidden=c.hidden, log_std_init=c.log_std_init, keep_bias=c.keep_bias)
        self.actor = Actor(self.shape).to(self.device)
        env.reset(seed=0)
        self.state_size = int(np.asarray(env.state()).size)
        critic_in = self.layout.observation_size + (self.state_size if c.algo == "mappo" else 0)
        self.critic = Critic(critic_in, c.hidden).to(self.device)
        self.optimizer = torch.optim.Adam([*self.actor.parameters(), *self.critic.parameters()],
                                          lr=c.learning_rate, eps=1e-5)
        self.state_norm = RunningNorm((self.state_size,))
        self.return_norm = RunningNorm(())
        self.updates = self.timesteps = self.env_steps = self.episodes = 0
        self.wall_s = 0.0

    # --- the critic's input ----------------------------------------------------------------
    def critic_input(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """(..., E, A, D) observations and (..., E, G) states -> the critic's input (..., E, A, ·)."""
        if self.config.algo == "ippo":
            return obs
        s = np.broadcast_to(self.state_norm.normalize(state)[..., None, :], obs.shape[:-1] + state.shape[-1:])
        return np.concatenate([s, obs], axis=-1).astype(np.float32)

    def values(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            flat = torch.as_tensor(x.reshape(-1, x.shape[-1]), device=self.device)
            return self.critic(flat).cpu().numpy().reshape(x.shape[:-1])

    # --- one update --------------------------------------------------------------------------
    def rollout(self) -> Rollout:
        c = self.config
        seeds = [episode_seed(c.seed, self.episodes + e) for e in range(c.num_envs)]
        self.episodes += c.num_envs
        if self.batched_env is not None:
            return collect_batched(self.batched_env, seeds, self.actor, c.deadzone, self.generator, self.device)
        return collect(self.envs, seeds, self.actor, c.deadzone, self.generator, self.device)

    def _scaled_rewards(self, reward: np.ndarray) -> np.ndarray:
        """Rewards over a running std of the discounted return (per env copy and agent stream)."""
        disc = np.zeros(reward.shape[1:])
        returns = []
        for t in range(reward.shape[0]):
            disc = disc * self.config.gamma + reward[t]
            returns.append(disc.copy())
        self.return_norm.update(np.stack(returns).reshape(-1))
        return reward / np.sqrt(self.return_norm.var + 1e-8)

    def update(self) -> dict[str, float]:
        """Collect one rollout and run the PPO epochs on it; returns the update's statistics."""
        c = self.config
        ro = self.rollout()
        self.state_norm.update(ro.state.reshape(-1, ro.state.shape[-1]))
        crit_in = self.critic_input(ro.obs, ro.state)
        adv, ret = gae(self._scaled_rewards(ro.reward), self.values(crit_in), c.gamma, c.gae_lambda)
        T, E, A = ro.reward.shape
        n = T * E * A
        dev = self.device

        def flat(x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.as_tensor(np.ascontiguousarray(x).reshape(n, *x.shape[3:]), dtype=dtype, device=dev)

        obs, mask = flat(ro.obs[:-1]), flat(ro.mask[:-1], torch.int8)
        x, cont, disc = flat(crit_in[:-1]), flat(ro.cont), flat(ro.disc, torch.int64)
        old_logp, adv_t, ret_t = flat(ro.logp), flat(adv), flat(ret)
        stats: dict[str, list[float]] = {k: [] for k in ("policy_loss", "value_loss", "entropy", "approx_kl",
                                                          "clip_fraction")}
        size = max(1, n // c.minibatches)
        params = [*self.actor.parameters(), *self.critic.parameters()]
        for _ in range(c.epochs):
            order = torch.randperm(n, generator=self.generator)
            for start in range(0, size * c.minibatches, size):  # equal minibatches; the < minibatches left over sit out
                idx = order[start:start + size].to(dev)
                logp, ent_d, _ = self.actor.evaluate(obs[idx], mask[idx], cont[idx], disc[idx])
                pg, approx_kl, clip_frac = clipped_surrogate(logp, old_logp[idx], normalize(adv_t[idx]), c.clip)
                v_loss = 0.5 * (self.critic(x[idx]) - ret_t[idx]).pow(2).mean()
                ent = ent_d.mean()
                loss = pg + c.vf_coef * v_loss - c.ent_coef * ent
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, c.max_grad_norm)
                self.optimizer.step()
                for key, value in (("policy_loss", pg), ("value_loss", v_loss), ("entropy", ent),
                                   ("approx_kl", approx_kl), ("clip_fraction", clip_frac)):
                    stats[key].append(float(value.detach()))
        self.updates += 1
        self.timesteps += n
        self.env_steps += T * E
        out = {k: float(np.mean(v)) for k, v in stats.items()}
        out["mean_episode_return"] = float(ro.episode_returns.mean())
        out["std_mean"] = float(self.actor.log_std.detach().exp().mean())
        return out

    # --- evaluation and persistence ------------------------------------------------------------
    def meta(self) -> MappoMeta:
        c = self.config
        opts = {"neighbor_slots": self.layout.neighbor_slots, "session_slots": self.layout.session_slots,
                "power_step_db": self.envs[0].power_step_db, "rate_step_octaves": self.envs[0].rate_step_octaves,
                "messages": self.envs[0].messages}
        return MappoMeta(c.algo, self.layout, opts, c.deadzone, asdict(self.shape), c.scenario, self.timesteps)

    def evaluate(self) -> list[float]:
        """exp(U/S) per eval seed of the deterministic actor as the ``rl`` controller."""
        c, meta = self.config, self.meta()
        actor = self.actor.to("cpu")
        try:
            make = lambda env: {a: MappoPolicy(actor, meta) for a in env.possible_agents}  # noqa: E731
            return policy_geo_means(EnvOptions(c.scenario, c.max_periods, c.objective, c.physics), make,
                                    c.eval_seeds, self.layout.message_size)
        finally:
            self.actor.to(self.device)

    def checkpoint(self) -> dict[str, Any]:
        meta = self.meta()
        cpu = lambda module: {k: v.detach().cpu() for k, v in module.state_dict().items()}  # noqa: E731
        return {
            "format": FORMAT, "version": FORMAT_VERSION, "algo": meta.algo, "layout": meta.layout.to_dict(),
            "rl_options": meta.rl_options, "deadzone": meta.deadzone, "actor_shape": meta.actor_shape,
            "scenario": meta.scenario, "timesteps": self.timesteps, "actor": cpu(self.actor),
            "trainer": {
                "config": json.dumps(self.config.to_dict()), "critic": cpu(self.critic),
                "optimizer": self.optimizer.state_dict(), "state_norm": self.state_norm.state_dict(),
                "return_norm": self.return_norm.state_dict(), "generator": self.generator.get_state(),
                "torch_rng": torch.get_rng_state(), "updates": self.updates, "timesteps": self.timesteps,
                "env_steps": self.env_steps, "episodes": self.episodes, "wall_s": self.wall_s,
            },
        }

    def save(self, path: Path) -> Path:
        """Write a checkpoint atomically (a temp file beside ``path``, then rename)."""
        with atomic_path(path, suffix=".pt") as tmp:
            torch.save(self.checkpoint(), tmp)
        return path

    def load(self, path: Path) -> None:
        data = torch.load(path, map_location="cpu", weights_only=True)
        meta_of(data)  # checks the format's fields
        tr = data["trainer"]
        self.actor.load_state_dict(data["actor"])
        self.critic.load_state_dict(tr["critic"])
        self.optimizer.load_state_dict(tr["optimizer"])
        self.state_norm.load_state_dict(tr["state_norm"])
        self.return_norm.load_state_dict(tr["return_norm"])
        self.generator.set_state(tr["generator"])
        torch.set_rng_state(tr["torch_rng"])
        for key in ("updates", "timesteps", "env_steps", "episodes"):
            setattr(self, key, int(tr[key]))
        self.wall_s = float(tr["wall_s"])

    def close(self) -> None:
        for env in self.envs:
            env.close()
        if self.batched_env is not None:
            self.batched_env.close()


def latest_checkpoint(out: Path) -> Path | None:
    folder = out / "checkpoints"
    found = [(int(m.group(1)), p) for p in folder.glob("model_*.pt") if (m := _CKPT.match(p.name))]
    return max(found)[1] if found else None


def _write_curve(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CURVE_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _read_curve(path: Path, until: int) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open() as f:
        return [r for r in csv.DictReader(f) if int(r["timesteps"]) <= until]


def train(config: MappoConfig, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train (or resume) per ``config``; returns the summary written to ``summary.json``."""
    from tqdm import tqdm

    torch.set_num_threads(config.torch_threads)
    out = Path(config.out)
    start = latest_checkpoint(out) if resume else None
    if not resume and latest_checkpoint(out) is not None:
        raise ValueError(f"--out: {out} already holds checkpoints; allowed: --resume, or another folder")
    trainer = Trainer(config)  # checks the device and the env options before anything is written
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "config.json", json.dumps(config.to_dict(), indent=2))
        if start is not None:
            trainer.load(start)
        rows = _read_curve(out / "curve.csv", trainer.timesteps)
        next_eval = trainer.timesteps if not rows else trainer.timesteps + config.eval_every
        next_ckpt = trainer.timesteps + config.checkpoint_every
        bar = tqdm(total=config.timesteps, initial=trainer.timesteps, unit="ts", disable=not progress,
                   desc=f"{config.algo} {config.scenario}")
        began = time.perf_counter() - trainer.wall_s
        if not rows:  # the untrained policy: the curve's first point
            rows.append({"update": 0, "timesteps": 0, "env_steps": 0, "wall_s": 0.0,
                         "eval_geo_mean_kbps": float(np.mean(trainer.evaluate()))})
            next_eval = config.eval_every
            trainer.save(out / "checkpoints" / "model_0.pt")  # the untrained (neutral) policy, for the report
        try:
            while trainer.timesteps < config.timesteps and not (0 < config.max_wall_s <= trainer.wall_s):
                stats = trainer.update()
                trainer.wall_s = time.perf_counter() - began
                row = {"update": trainer.updates, "timesteps": trainer.timesteps, "env_steps": trainer.env_steps,
                       "wall_s": round(trainer.wall_s, 2), **{k: round(v, 6) for k, v in stats.items()}}
                done = trainer.timesteps >= config.timesteps or 0 < config.max_wall_s <= trainer.wall_s
                if trainer.timesteps >= next_eval or done:
                    row["eval_geo_mean_kbps"] = round(float(np.mean(trainer.evaluate())), 4)
                    next_eval += config.eval_every
                rows.append(row)
                _write_curve(out / "curve.csv", rows)
                if trainer.timesteps >= next_ckpt:
                    trainer.save(out / "checkpoints" / f"model_{trainer.timesteps}.pt")
                    next_ckpt += config.checkpoint_every
                bar.update(trainer.timesteps - bar.n)
                bar.set_postfix(ret=f"{stats['mean_episode_return']:.1f}",
                                geo=row.get("eval_geo_mean_kbps", ""))
        except KeyboardInterrupt:
            path = trainer.save(out / "checkpoints" / f"model_{trainer.timesteps}.pt")
            print(f"interrupted: checkpoint {path}; continue with --resume")
            raise
        bar.close()
        trainer.save(out / "checkpoints" / f"model_{trainer.timesteps}.pt")
        trainer.save(out / "model.pt")
        final = [r for r in rows if r.get("eval_geo_mean_kbps") not in (None, "")]
        summary = {"algo": config.algo, "scenario": config.scenario, "timesteps": trainer.timesteps,
                   "env_steps": trainer.env_steps, "updates": trainer.updates, "wall_s": trainer.wall_s,
                   "eval_seeds": list(config.eval_seeds),
                   "final_eval_geo_mean_kbps": float(final[-1]["eval_geo_mean_kbps"]) if final else None,
                   "resumed_from": None if start is None else str(start)}
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
        return summary
    finally:
        trainer.close()
