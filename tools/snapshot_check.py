"""Record the env's snapshots and observations over a seeded run, and compare two recordings.

    python -m tools.snapshot_check record before.npz              # s3, s5, swarm32; seeds 0, 1; 20 periods
    python -m tools.snapshot_check record after.npz --scenarios s1 s2 swarm32
    python -m tools.snapshot_check compare before.npz after.npz   # exit 1 unless equal (to --rtol)

A check that a speed-up changed no result: run ``record`` on the commit before the change (from a
``git archive`` export with this file copied in, ``PYTHONPATH`` at the export) and after it, then
``compare``. Every array of every `Snapshot`, every agent's observation, reward and the objective are
recorded after each period. The actions are seeded: random motion (velocity setpoints, position
setpoints within 3 m, hover), powers within 6 dB of the maximum, messages and controller-set rates,
and every 5 periods fewest-hop routes on the snapshot's radio range, so positions, routes, rates and
the data plane all change during the run.

Scenario names are registered scenarios, or ``obstacles<N>``: the generated N-node grid swarm with
every node free to fly and 20 seeded boxes (built here, so that any commit can record it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

import swarm_env
from swarm_env.network import min_hop_routes
from swarm_env.radio.range import in_radio_range
from swarm_env.units import dbm_to_w


def scenario_named(name: str) -> swarm_env.Scenario:
    if not name.startswith("obstacles"):
        return swarm_env.scenarios.get(name)
    sc = swarm_env.scenarios.swarm(int(name[len("obstacles"):]))
    rng = np.random.default_rng(17)
    lo, hi = np.asarray(sc.bounds.min_m), np.asarray(sc.bounds.max_m)
    boxes = []
    for j in range(20):
        centre, half = rng.uniform(lo, hi), rng.uniform(1.0, 8.0, 3)
        boxes.append(swarm_env.Obstacle(f"box{j}", tuple(centre - half), tuple(centre + half)))
    nodes = tuple(replace(node, hold=False) for node in sc.nodes)
    return sc.with_changes(name=name, nodes=nodes, obstacles=tuple(boxes))


def _flatten(prefix: str, value, out: dict[str, np.ndarray]) -> None:
    if isinstance(value, dict):
        for key, sub in value.items():
            _flatten(f"{prefix}/{key}", sub, out)
    elif isinstance(value, (tuple, list)) and value and isinstance(value[0], (tuple, type(None))):
        # paths: per session a tuple of node indices or None; -2 marks a broken path
        for s, path in enumerate(value):
            out[f"{prefix}/{s}"] = np.asarray([-2] if path is None else path, dtype=np.int64)
    else:
        out[prefix] = np.asarray(value)


def record(scenario_names: Sequence[str], seeds: Sequence[int], periods: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name in scenario_names:
        sc = scenario_named(name)
        for seed in seeds:
            env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=periods + 1)
            obs, _ = env.reset(seed=seed)
            rng = np.random.default_rng(1000 + seed)
            key = f"{name}/seed{seed}"
            _flatten(f"{key}/t0/obs", obs, out)
            lo, hi = np.asarray(sc.bounds.min_m), np.asarray(sc.bounds.max_m)
            p_max = sc.power_limits_dbm()[1]
            for t in range(1, periods + 1):
                actions = {a: env.keep_action(a) for a in env.agents}
                snap = env.snapshot()
                if t % 5 == 0:  # fewest-hop routes on the current radio range
                    reach = in_radio_range(snap.gain, dbm_to_w(p_max), snap.noise_w)
                    routes = min_hop_routes(reach, sc.session_endpoints()[1])
                    for i, a in enumerate(env.agents):
                        actions[a]["next_hop"] = np.where(routes[:, i] < 0, sc.num_nodes, routes[:, i])
                for i, a in enumerate(env.agents):
                    act = actions[a]
                    act["motion_mode"] = int(rng.integers(0, 3))
                    act["velocity_mps"] = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
                    target = snap.positions_m[i] + rng.uniform(-3.0, 3.0, 3)
                    act["position_m"] = np.clip(target, lo, hi).astype(np.float32)
                    act["tx_power_dbm"] = np.array([rng.uniform(p_max[i] - 6.0, p_max[i])], dtype=np.float32)
                    act["message"] = rng.normal(0.0, 1.0, act["message"].shape).astype(np.float32)
                    act["set_rate"] = (rng.random(act["set_rate"].shape) < 0.3).astype(np.int8)
                    act["source_rate_bps"] = rng.uniform(1e3, 1e5, act["source_rate_bps"].shape).astype(np.float32)
                obs, rewards, _, _, _ = env.step(actions)
                snap = env.snapshot()
                prefix = f"{key}/t{t}"
                for field in snap.__dataclass_fields__:
                    if field not in ("node_ids", "session_ids", "objective"):
                        _flatten(f"{prefix}/snap/{field}", getattr(snap, field), out)
                _flatten(f"{prefix}/obs", obs, out)
                out[f"{prefix}/rewards"] = np.array([rewards[a] for a in sorted(rewards)])
            env.close()
    return out


def compare(a: dict[str, np.ndarray], b: dict[str, np.ndarray], rtol: float) -> list[str]:
    """Human-readable differences; empty when every array is equal (bitwise, or to ``rtol``)."""
    problems = [f"only in the first: {k}" for k in sorted(set(a) - set(b))]
    problems += [f"only in the second: {k}" for k in sorted(set(b) - set(a))]
    for key in sorted(set(a) & set(b)):
        x, y = a[key], b[key]
        if x.shape != y.shape or x.dtype != y.dtype:
            problems.append(f"{key}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
        elif rtol == 0.0:
            if not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                problems.append(f"{key}: {np.count_nonzero(x != y)} of {x.size} entries differ")
        elif not np.allclose(x, y, rtol=rtol, atol=0.0, equal_nan=True):
            problems.append(f"{key}: differs beyond rtol {rtol:g}")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.snapshot_check", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="run the scenarios and write every snapshot to an .npz file")
    rec.add_argument("output")
    rec.add_argument("--scenarios", nargs="+", default=["s3", "s5", "swarm32"])
    rec.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    rec.add_argument("--periods", type=int, default=20)
    cmp_ = sub.add_parser("compare", help="compare two recordings")
    cmp_.add_argument("first")
    cmp_.add_argument("second")
    cmp_.add_argument("--rtol", type=float, default=0.0, help="0 (default): bit-identical")
    args = parser.parse_args(argv)
    if args.command == "record":
        data = record(args.scenarios, args.seeds, args.periods)
        np.savez_compressed(args.output, **data)
        print(f"{args.output}: {len(data)} arrays from {args.scenarios}, seeds {args.seeds}, {args.periods} periods")
        return 0
    with np.load(args.first) as fa, np.load(args.second) as fb:
        problems = compare(dict(fa), dict(fb), args.rtol)
        count = len(fa.files)
    for line in problems[:50]:
        print(line)
    if problems:
        print(f"{len(problems)} differences")
        return 1
    print(f"identical: {count} arrays" + ("" if args.rtol == 0 else f" (rtol {args.rtol:g})"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
