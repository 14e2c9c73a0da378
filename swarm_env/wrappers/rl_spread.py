"""How much of an observation vector moves during an episode: the degenerate-dimension check.

    python -m swarm_env.wrappers.rl_spread --scenario s3 --steps 20 --seed 0

A dimension is degenerate when its standard deviation over every (agent, step) of a seeded episode
is below 1e-3. The RL view plays random masked actions (``action_space.sample(mask=...)``), the flat
view uniform random actions in its Box; both start from the same seed. For the RL view the report
also counts the dimensions that are structurally empty (slots that never hold a node or a session,
``next_hop_of`` columns of empty session slots), which no episode can move.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import numpy as np

DEGENERATE_STD = 1e-3


def degenerate_fraction(rows: np.ndarray, threshold: float = DEGENERATE_STD) -> float:
    """The fraction of columns of ``rows`` (samples × dims) whose std is below ``threshold``."""
    rows = np.asarray(rows, dtype=float)
    return float(np.mean(rows.std(axis=0) < threshold))


def rl_view_rows(scenario: str, steps: int = 20, seed: int = 0, **options: Any) -> tuple[np.ndarray, Any]:
    """(samples × dims observations of every agent at reset and after each step, the env)."""
    import swarm_env

    env = swarm_env.rl_env(scenario, max_periods=steps, **options)
    obs, _ = env.reset(seed=seed)
    env.action_space(env.possible_agents[0]).seed(seed)
    rows = [o["observation"] for o in obs.values()]
    while env.agents:
        actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
        obs, *_ = env.step(actions)
        rows += [o["observation"] for o in obs.values()]
    env.close()
    return np.stack(rows), env


def flat_view_rows(scenario: str, steps: int = 20, seed: int = 0, **options: Any) -> np.ndarray:
    """The same for `FlatParallelEnv` with uniform random actions in [-1, 1]."""
    import swarm_env
    from swarm_env.wrappers.flat import FlatParallelEnv

    env = FlatParallelEnv(swarm_env.parallel_env(scenario, physics="kinematic", max_periods=steps, **options))
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = list(obs.values())
    while env.agents:
        actions = {a: rng.uniform(-1.0, 1.0, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        obs, *_ = env.step(actions)
        rows += list(obs.values())
    env.close()
    return np.stack(rows)


def structurally_empty(rows: np.ndarray, layout: Any) -> np.ndarray:
    """(dims,) bool: the RL view's dimensions of slots that never held a node or a session in ``rows``,
    and the ``next_hop_of`` columns of session slots that never held one."""
    sl = layout.observation_slices()
    empty = np.zeros(rows.shape[1], dtype=bool)
    session_empty = [not rows[:, sl[f"sessions[{j}].present"]].any() for j in range(layout.session_slots)]
    for j, none in enumerate(session_empty):
        if none:
            empty[sl[f"sessions[{j}].present"].start:sl[f"sessions[{j}].min_rate"].stop] = True
    for k in range(layout.neighbor_slots):
        prefix = f"neighbors[{k}]"
        if not rows[:, sl[f"{prefix}.present"]].any():
            empty[sl[f"{prefix}.present"].start:sl[f"{prefix}.message"].stop] = True
        else:
            start = sl[f"{prefix}.next_hop_of"].start
            for j, none in enumerate(session_empty):
                empty[start + j] |= none
    return empty


def report(scenario: str, steps: int = 20, seed: int = 0, **options: Any) -> dict[str, Any]:
    """The RL view's and the flat view's degenerate fractions on one seeded episode."""
    rl_rows, env = rl_view_rows(scenario, steps, seed, **options)
    dead = rl_rows.std(axis=0) < DEGENERATE_STD
    empty = structurally_empty(rl_rows, env.layout)
    flat_options = {k: v for k, v in options.items() if k == "message_size"}
    flat = flat_view_rows(scenario, steps, seed, **flat_options)
    return {
        "scenario": scenario, "steps": steps, "seed": seed, "options": options,
        "rl_dims": int(rl_rows.shape[1]), "rl_degenerate": float(dead.mean()),
        "rl_structurally_empty": float(empty.mean()),
        "rl_degenerate_outside_empty_slots": float(dead[~empty].mean()) if (~empty).any() else 0.0,
        "flat_dims": int(flat.shape[1]), "flat_degenerate": degenerate_fraction(flat),
    }


def main(argv: Sequence[str] | None = None) -> None:
    from swarm_env.arguments import integer

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="s3")
    parser.add_argument("--steps", type=integer(1), default=20)
    parser.add_argument("--seed", type=integer(0), default=0)
    parser.add_argument("--neighbor-slots", type=integer(1), default=None)
    parser.add_argument("--session-slots", type=integer(1), default=None)
    parser.add_argument("--message-size", type=integer(0), default=None)
    args = parser.parse_args(argv)
    options = {k: v for k, v in (("neighbor_slots", args.neighbor_slots), ("session_slots", args.session_slots),
                                 ("message_size", args.message_size)) if v is not None}
    r = report(args.scenario, args.steps, args.seed, **options)
    print(f"{r['scenario']}, {r['steps']} steps, seed {r['seed']}, options {r['options'] or 'default'}; "
          f"std < {DEGENERATE_STD:g} over every (agent, step):")
    print(f"  RL view:   {r['rl_degenerate']:.1%} of {r['rl_dims']} dims "
          f"({r['rl_structurally_empty']:.1%} are empty slots; "
          f"{r['rl_degenerate_outside_empty_slots']:.1%} of the others)")
    print(f"  flat view: {r['flat_degenerate']:.1%} of {r['flat_dims']} dims")


if __name__ == "__main__":
    main()
