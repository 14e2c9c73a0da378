"""Train an RL policy for the SwarmControl env: ``python -m experiments.train --scenario toy --timesteps 20000``.

``--engine sb3`` (default) trains one shared SB3 policy (PPO by default, any SB3 algorithm by name)
over SuperSuit vector envs of the flat view; ``--algo mappo|ippo --view rl --from-scratch`` trains
the torch MAPPO/IPPO baseline on the RL view (`experiments.rl.mappo`); ``--engine rllib`` trains
RLlib PPO through ``ParallelPettingZooEnv``. ``--device cpu|cuda`` is honoured by SB3 and MAPPO.
``--resume`` continues the run in ``--out`` from its newest checkpoint, with the saved config
(``--timesteps`` may raise the target). See docs/rl.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULTS = {
    "scenario": "toy", "objective": "max_log_rate", "physics": "kinematic", "periods": 60, "message_size": None,
    "algo": "PPO", "timesteps": 20_000, "seed": 0, "out": "runs/rl", "num_envs": 2, "num_cpus": 1,
    "eval_every": 0, "eval_seeds": "100,101,102", "checkpoint_every": 0, "bc_episodes": 0, "bc_epochs": 100,
    "algo_kwargs": "{}", "env_options": "{}", "torch_threads": 1, "iterations": 2, "device": "cpu",
}
MAPPO_ALGOS = ("mappo", "ippo")


BASELINES = ("swarmcontrol", "jotp", "best_response")  # the message-passing schemes evaluated beside the model


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m experiments.train", description=__doc__.splitlines()[0])
    add = p.add_argument
    add("--engine", choices=("sb3", "rllib"), default="sb3", help="sb3 (one machine) or rllib (Ray)")
    add("--scenario", help=f"scenario name (default {DEFAULTS['scenario']})")
    add("--objective", help="max_log_rate, min_power or max_sum_rate (default max_log_rate)")
    add("--physics", choices=("kinematic", "pybullet"), help="flight backend (default kinematic)")
    add("--periods", type=int, help=f"control periods per episode (default {DEFAULTS['periods']})")
    add("--message-size", type=int, help="floats per message (default: 32, or more if SwarmControl/JOTP need it)")
    add("--env-options", help='JSON of other swarm_env.parallel_env options, e.g. \'{"reward_split": "local"}\'')
    add("--algo", help="SB3 algorithm by name: PPO (default), A2C, SAC, TD3, DDPG, or sb3-contrib's; "
                       "or mappo / ippo (the RL view, experiments.rl.mappo)")
    add("--view", choices=("flat", "rl"), help="flat (SB3, default) or rl (swarm_env.rl_env; --algo mappo|ippo)")
    add("--from-scratch", action="store_true", help="no behaviour cloning (MAPPO/IPPO always start from scratch)")
    add("--device", help="torch device of the learner: cpu (default), cuda, cuda:<i>")
    add("--max-minutes", type=float, help="MAPPO/IPPO: stop (resumable) after this much training wall time")
    add("--algo-kwargs", help='JSON of extra algorithm options, e.g. \'{"learning_rate": 1e-4}\'')
    add("--timesteps", type=int, help="total SB3 timesteps = agent-steps (default 20000)")
    add("--iterations", type=int, help="RLlib training iterations (--engine rllib; default 2)")
    add("--seed", type=int, help="seed of the model, the env streams and behaviour cloning (default 0)")
    add("--out", help="output folder (default runs/rl)")
    add("--num-envs", type=int, help="env copies, each contributing all its agents to the batch (default 2)")
    add("--num-cpus", type=int, help="1: step the copies in this process; 2: in 2 worker processes")
    add("--eval-every", type=int, help="evaluate every N timesteps against the baselines (0: only at the end)")
    add("--eval-seeds", help="comma-separated evaluation seeds (default 100,101,102)")
    add("--checkpoint-every", type=int, help="checkpoint every N timesteps (0: only at the end)")
    add("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    add("--bc-episodes", type=int, help="warm start: clone SwarmControl on N episodes first (0: off)")
    add("--bc-epochs", type=int, help="behaviour-cloning epochs (default 100)")
    add("--torch-threads", type=int, help="torch CPU threads of the learner (default 1)")
    add("--batched", action="store_true", help="MAPPO/IPPO: roll out in one batched env of --num-envs worlds "
                                               "(swarm_env.batched_env) instead of separate env copies")
    add("--quiet", action="store_true", help="no progress output")
    return p


def _value(args: argparse.Namespace, name: str):
    got = getattr(args, name)
    return DEFAULTS[name] if got is None else got


def _json_object(args: argparse.Namespace, name: str) -> dict:
    flag = "--" + name.replace("_", "-")
    try:
        value = json.loads(_value(args, name))
    except json.JSONDecodeError as err:
        raise ValueError(f"{flag}: got {getattr(args, name)!r}; allowed: a JSON object ({err})") from None
    if not isinstance(value, dict):
        raise ValueError(f"{flag}: got {getattr(args, name)!r}; allowed: a JSON object")
    return value


def _config(args: argparse.Namespace):
    from experiments.rl.envs import EnvSpec, teacher_message_size
    from experiments.rl.sb3_train import TrainConfig

    if args.batched:
        raise ValueError("--batched: allowed only with --algo mappo or ippo --view rl (SB3 on the batched world: "
                         "swarm_env.batched.vec_env.BatchedVecEnv)")
    message_size = args.message_size
    if message_size is None:
        message_size = teacher_message_size(_value(args, "scenario"), _value(args, "physics"))
    else:  # the baselines evaluated in the same env must fit their messages (else: a failure after training)
        need = teacher_message_size(_value(args, "scenario"), _value(args, "physics"), schemes=BASELINES, floor=1)
        if message_size < need:
            raise ValueError(f"--message-size: got {message_size}; allowed: an integer >= {need} (what "
                             f"{', '.join(BASELINES)} need on {_value(args, 'scenario')})")
    try:
        seeds = tuple(int(s) for s in str(_value(args, "eval_seeds")).split(",") if s.strip())
    except ValueError:
        raise ValueError(f"--eval-seeds: got {args.eval_seeds!r}; allowed: comma-separated integers") from None
    algo_kwargs = _json_object(args, "algo_kwargs")
    env_options = _json_object(args, "env_options")
    env = EnvSpec(scenario=_value(args, "scenario"), objective=_value(args, "objective"),
                  physics=_value(args, "physics"), max_periods=_value(args, "periods"),
                  message_size=message_size, options=env_options)
    return TrainConfig(env=env, algo=_value(args, "algo"), timesteps=_value(args, "timesteps"),
                       seed=_value(args, "seed"), out=_value(args, "out"), num_envs=_value(args, "num_envs"),
                       num_cpus=_value(args, "num_cpus"), eval_every=_value(args, "eval_every"), eval_seeds=seeds,
                       checkpoint_every=_value(args, "checkpoint_every"), bc_episodes=_value(args, "bc_episodes"),
                       bc_epochs=_value(args, "bc_epochs"), algo_kwargs=algo_kwargs,
                       torch_threads=_value(args, "torch_threads"), device=_value(args, "device"))


def _resumed_config(args: argparse.Namespace):
    from experiments.rl.sb3_train import TrainConfig

    path = Path(_value(args, "out")) / "config.json"
    if not path.is_file():
        raise ValueError(f"--resume: no {path}; allowed: an --out folder of an earlier run")
    config = TrainConfig.from_dict(json.loads(path.read_text()))
    changes = {k: getattr(args, k) for k in ("timesteps", "eval_every", "checkpoint_every", "num_cpus", "device")
               if getattr(args, k) is not None}
    return TrainConfig.from_dict({**config.to_dict(), **changes, "env": config.env.to_dict()})


def _mappo_timesteps(args: argparse.Namespace) -> int:
    """--timesteps; with --max-minutes and no --timesteps the budget is the wall time alone."""
    if args.timesteps is None and args.max_minutes:
        return 10**12
    return int(_value(args, "timesteps"))


def _mappo_config(args: argparse.Namespace):
    from experiments.rl.mappo import MappoConfig

    if args.view == "flat":
        raise ValueError(f"--view: got 'flat'; allowed: rl with --algo {args.algo} "
                         "(MAPPO/IPPO act in swarm_env.rl_env)")
    if args.bc_episodes:
        raise ValueError(f"--bc-episodes: got {args.bc_episodes}; allowed: 0 with --algo {args.algo} (from scratch)")
    out = Path(_value(args, "out"))
    if args.resume:
        path = out / "config.json"
        if not path.is_file():
            raise ValueError(f"--resume: no {path}; allowed: an --out folder of an earlier run")
        raw = json.loads(path.read_text())
        for key in ("timesteps", "eval_every", "checkpoint_every"):
            if getattr(args, key) is not None:
                raw[key] = getattr(args, key)
        if args.max_minutes is not None:
            raw["max_wall_s"] = 60.0 * args.max_minutes
        if args.device is not None:
            raw["device"] = args.device
        return MappoConfig.from_dict(raw)
    rl_options = _json_object(args, "env_options")
    if args.message_size is not None:
        rl_options["message_size"] = args.message_size
    try:
        seeds = tuple(int(s) for s in str(args.eval_seeds or "100,101,102,103,104").split(",") if s.strip())
    except ValueError:
        raise ValueError(f"--eval-seeds: got {args.eval_seeds!r}; allowed: comma-separated integers") from None
    raw = {"algo": args.algo.lower(), "scenario": _value(args, "scenario"), "physics": _value(args, "physics"),
           "max_periods": _value(args, "periods"), "objective": _value(args, "objective"), "rl_options": rl_options,
           "timesteps": _mappo_timesteps(args), "seed": _value(args, "seed"), "out": str(out),
           "device": _value(args, "device"), "eval_seeds": seeds, "max_wall_s": 60.0 * (args.max_minutes or 0.0),
           "torch_threads": _value(args, "torch_threads"), "batched": bool(args.batched)}
    if args.num_envs is not None:
        raw["num_envs"] = args.num_envs
    raw.update({k: getattr(args, k) for k in ("eval_every", "checkpoint_every") if getattr(args, k) is not None})
    kwargs = _json_object(args, "algo_kwargs")
    for key in kwargs:
        if key in raw:
            raise ValueError(f"algo_kwargs.{key}: set by its own option; allowed: the MAPPO hyperparameters "
                             "(learning_rate, num_envs, epochs, ...), not the run's options")
    return MappoConfig.from_dict({**raw, **kwargs}, "algo_kwargs")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if str(args.algo or "").lower() in MAPPO_ALGOS:
            from experiments.rl.mappo import train as train_mappo

            summary = train_mappo(_mappo_config(args), resume=args.resume, progress=not args.quiet)
            print(json.dumps(summary, indent=2))
            return 0
        if args.view == "rl":
            raise ValueError(f"--view: got 'rl' with --algo {args.algo or DEFAULTS['algo']}; allowed: --algo mappo "
                             "or ippo (the SB3 path trains on the flat view: --view flat)")
        if args.engine == "rllib":
            from experiments.rl.rllib_train import train_rllib

            config = _config(args)
            result = train_rllib(config.env, iterations=_value(args, "iterations"), seed=config.seed,
                                 out=config.out, num_env_runners=config.num_cpus - 1, progress=not args.quiet)
            print(json.dumps(result, indent=2))
            return 0
        from experiments.rl.sb3_train import train

        config = _resumed_config(args) if args.resume else _config(args)
        train(config, resume=args.resume, progress=not args.quiet)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        need = ("the ray extra in its own venv: python -m experiments.rl.ray_venv create, then .venv-ray/bin/python "
                "-m experiments.train --engine rllib ..."
                if args.engine == "rllib" else 'the rl extra: pip install stable-baselines3 supersuit "torch==2.13.0"')
        print(f"error: {err.name or err}: not installed; allowed: {need} (see docs/rl.md)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
