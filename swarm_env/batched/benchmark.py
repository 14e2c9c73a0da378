"""Speed of the batched world beside VMAS, in one run: ``python -m swarm_env.benchmark --batched``.

For each world size (the paper's 8-node s3, under the FDM MAC and under random access, and the
generated 32-drone swarm) and each batch B, one `BatchedRLEnv.step_arrays` per period: the whole
RL step, i.e. decoding the actions, flight, radio, MAC, data plane, AIMD, messages, the Dict views,
the RL vectors and masks, and the rewards. The actions are random continuous steps (powers, rates,
velocities, messages) with every route kept. VMAS's ``simple_spread`` with the same number of agents
and the same batch runs in the same process, on torch with one CPU thread, when the ``bench`` extra
is installed. Env steps/s = B / (wall time of one batched step); agent steps/s = env steps/s × N.

``--memory`` measures, each in a fresh process, the peak RSS of 4 096 worlds of s3 and of one world
of the 1 000-drone swarm (every node flying, 20 obstacles).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

import swarm_env
from swarm_env.benchmarking import target_mark

# the batch sizes at which the issue asks the batched world to match VMAS (agents -> worlds)
VMAS_TARGETS = {8: 1024, 32: 256}
SIZES = (("s3_fdm", 8), ("s3", 8), ("swarm32", 32))
# untimed steps before the timed ones, for both simulators: the first steps of a fresh batch pay for
# first-touch page faults and the allocator's growth, which a training run pays once
WARMUP_STEPS = 3


def time_batched_env(scenario: str, num_worlds: int, periods: int, seed: int = 0) -> dict[str, float]:
    """Median wall time of one batched RL step over ``periods`` steps (after ``WARMUP_STEPS``)."""
    env = swarm_env.batched_env(scenario, num_worlds=num_worlds, max_cycles=10**6)
    env.reset(seed=seed)
    lay = env.layout
    n = len(env.possible_agents)
    rng = np.random.default_rng(seed)
    keep = np.tile(np.array(lay.discrete_nvec) - 1, (num_worlds, n, 1))
    times = []
    for period in range(WARMUP_STEPS + periods):
        cont = rng.uniform(-1.0, 1.0, (num_worlds, n, lay.continuous_size))
        start = time.perf_counter()
        env.step_arrays(cont, keep)
        if period >= WARMUP_STEPS:
            times.append(time.perf_counter() - start)
    env.close()
    step_s = float(np.median(times))
    return {"step_ms": 1e3 * step_s, "env_steps_per_s": num_worlds / step_s,
            "agent_steps_per_s": num_worlds * n / step_s}


def vmas_available() -> bool:
    try:
        import vmas  # noqa: F401
    except ImportError:
        return False
    return True


def time_vmas(num_agents: int, num_worlds: int, periods: int, seed: int = 0, device: str = "cpu"
              ) -> dict[str, float] | None:
    """Median wall time of one VMAS ``simple_spread`` step (torch, one CPU thread); None without vmas."""
    if not vmas_available():
        return None
    import torch
    import vmas

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = vmas.make_env("simple_spread", num_envs=num_worlds, device=device, continuous_actions=True,
                            n_agents=num_agents, seed=seed)
        env.reset()
        gen = torch.Generator(device=device).manual_seed(seed)
        times = []
        for period in range(WARMUP_STEPS + periods):
            actions = [torch.rand(num_worlds, 2, generator=gen, device=device) * 2 - 1 for _ in range(num_agents)]
            start = time.perf_counter()
            env.step(actions)
            if device != "cpu":
                torch.cuda.synchronize()
            if period >= WARMUP_STEPS:
                times.append(time.perf_counter() - start)
    finally:
        torch.set_num_threads(threads)
    step_s = float(np.median(times))
    return {"step_ms": 1e3 * step_s, "env_steps_per_s": num_worlds / step_s,
            "agent_steps_per_s": num_worlds * num_agents / step_s}


def periods_for(num_worlds: int, num_agents: int, periods: int) -> int:
    """Fewer timed steps where one step is long (thousands of worlds of 32 drones)."""
    return max(2, min(periods, (periods * 1024) // max(num_worlds * num_agents // 8, 1)))


def batched_table(batches: Sequence[int], periods: int, seed: int = 0, include_targets: bool = True,
                  sizes: Sequence[tuple[str, int]] = SIZES) -> list[str]:
    """The benchmark's rows, ours and VMAS's side by side (see the module docstring); the batches at
    which the issue sets a target (8 × 1 024, 32 × 256) are added unless ``include_targets`` is off."""
    have_vmas = vmas_available()
    head = (f"{'world':<9} {'agents':>6} {'B':>5} | {'ours ms/step':>12} {'env steps/s':>12} {'agent steps/s':>13}"
            f" | {'VMAS ms/step':>12} {'env steps/s':>12} | {'ours/VMAS':>9}")
    lines = [head, "-" * len(head)]
    jobs = [(name, agents, b) for name, agents in sizes
            for b in sorted(set(batches) | ({VMAS_TARGETS[agents]} if include_targets else set()))]
    vmas_cache: dict[tuple[int, int], dict[str, float] | None] = {}
    for name, agents, b in tqdm(jobs, desc="batched benchmark", unit="run"):
        count = periods_for(b, agents, periods)
        ours = time_batched_env(name, b, count, seed)
        if (agents, b) not in vmas_cache:
            vmas_cache[agents, b] = time_vmas(agents, b, count, seed) if have_vmas else None
        ref = vmas_cache[agents, b]
        if ref is None:
            vm = f"{'-':>12} {'-':>12} | {'-':>9}"
            mark = ""
        else:
            ratio = ours["env_steps_per_s"] / ref["env_steps_per_s"]
            vm = f"{ref['step_ms']:>12.2f} {ref['env_steps_per_s']:>12.0f} | {ratio:>8.2f}x"
            target = 1.0 if VMAS_TARGETS.get(agents) == b else None
            mark = target_mark(ratio, target, "higher")
            mark = f"  (target >= 1x) {mark}".rstrip() if target else ""
        lines.append(f"{name:<9} {agents:>6} {b:>5} | {ours['step_ms']:>12.2f} {ours['env_steps_per_s']:>12.0f} "
                     f"{ours['agent_steps_per_s']:>13.0f} | {vm}{mark}")
    if not have_vmas:
        lines.append("VMAS not installed: pip install -e .[bench] (after torch==2.13.0) to time it beside ours")
    lines.append(gpu_line())
    return lines


def gpu_line() -> str:
    try:
        import torch
    except ImportError:
        return "GPU: torch not installed"
    if not torch.cuda.is_available():
        return "GPU: none on this machine (the batched world runs on numpy; its torch backend is not built yet)"
    return (f"GPU: {torch.cuda.get_device_name(0)} present; the batched world's torch backend is not built yet, "
            "so only VMAS could use it")


def peak_rss_mib() -> float:
    """This process's own peak RSS: ``VmHWM`` where Linux reports it (``ru_maxrss`` carries a forked
    parent's peak across ``exec``), else ``ru_maxrss``."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _memory_probe(kind: str) -> dict[str, Any]:
    """Run in a fresh process: build and step the named workload, report the peak RSS."""
    if kind == "s3x4096":
        env = swarm_env.batched_env("s3", num_worlds=4096)
        env.reset(seed=0)
        lay = env.layout
        n = len(env.possible_agents)
        keep = np.tile(np.array(lay.discrete_nvec) - 1, (4096, n, 1))
        for _ in range(2):
            env.step_arrays(np.zeros((4096, n, lay.continuous_size)), keep)
    elif kind == "swarm1000":
        from swarm_env.batched.commands import BatchedCommands
        from swarm_env.batched.world import BatchedWorld
        from swarm_env.environment.config import EnvConfig

        sc = swarm_env.scenarios.swarm(1000, num_obstacles=20, hold_endpoints=False)
        world = BatchedWorld(sc, EnvConfig(physics="kinematic"), 1)
        world.reset(0)
        rng = np.random.default_rng(0)
        n, s = sc.num_nodes, len(sc.sessions)
        for _ in range(2):
            world.step(BatchedCommands(
                motion_mode=np.ones((1, n), dtype=np.int64), velocity_mps=rng.uniform(-2, 2, (1, n, 3)),
                position_m=np.zeros((1, n, 3)), tx_power_dbm=world.tx_power_dbm.copy(), next_hop=world.next_hop.copy(),
                set_rate=np.zeros((1, s), dtype=bool), source_rate_bps=np.zeros((1, s)),
                messages=np.zeros((1, n, world.config.message_size), dtype=np.float32)))
    else:
        raise ValueError(f"kind: got {kind!r}; allowed: s3x4096, swarm1000")
    return {"kind": kind, "peak_rss_mib": peak_rss_mib()}


def memory_lines() -> list[str]:
    lines = []
    for kind, label in (("s3x4096", "4 096 worlds of s3 (batched RL env, 2 steps)"),
                        ("swarm1000", "one 1 000-drone world, 20 obstacles (batched world, 2 steps)")):
        out = subprocess.run([sys.executable, "-c", f"import json, swarm_env.batched.benchmark as b; "
                              f"print(json.dumps(b._memory_probe({kind!r})))"],
                             capture_output=True, text=True, check=True)
        rss = json.loads(out.stdout.strip().splitlines()[-1])["peak_rss_mib"]
        lines.append(f"peak RSS, {label}: {rss:.0f} MiB")
    return lines
