"""After `warm_up`, a run compiles nothing more: every kernel's production call has the type the
warm-up loaded (a new type would compile in the middle of a period, a lost deadline in real time)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent('''
    import numpy as np
    from numba.core.registry import CPUDispatcher
    import swarm_env
    from swarm_env.benchmark import large_swarm
    from swarm_env.compiled import warm_up
    import swarm_env.environment.observations, swarm_env.flight.kernels, swarm_env.network.flow_kernel
    import swarm_env.radio.collisions, swarm_env.radio.obstacles, swarm_env.wrappers.rl_encode

    modules = [swarm_env.environment.observations, swarm_env.flight.kernels, swarm_env.network.flow_kernel,
               swarm_env.radio.collisions, swarm_env.radio.obstacles, swarm_env.wrappers.rl_encode]

    def signatures():
        return {(m.__name__, name): len(obj.signatures) for m in modules for name, obj in vars(m).items()
                if isinstance(obj, CPUDispatcher) and not name.startswith(("_water_fill", "_max_min_share",
                                                                           "_pairwise", "_row_top", "_world_"))}

    warm_up()
    before = signatures()
    for sc in ["s3", "s3_fdm", "swarm32", large_swarm(70, 3, 0)]:
        env = swarm_env.parallel_env(sc, physics="kinematic", max_periods=20)
        env.reset(seed=0)
        actions = {a: env.keep_action(a) for a in env.agents}
        for a in env.agents:
            actions[a]["motion_mode"] = 1
            actions[a]["velocity_mps"] = np.full(3, 0.5, dtype=np.float32)
        for _ in range(4):
            env.step(actions)
    rl = swarm_env.rl_env("s5", max_cycles=50)
    rl.reset(seed=0)
    for _ in range(4):
        rl.step({a: rl.neutral_action(a) for a in rl.agents})
    batched = swarm_env.batched_env("s3", num_worlds=3, max_cycles=50)
    batched.reset(seed=0)
    for _ in range(4):
        batched.step({a: batched.neutral_actions() for a in batched.possible_agents})
    after = signatures()
    grown = {key: (before.get(key, 0), count) for key, count in after.items() if count != before.get(key, 0)}
    assert not grown, f"compiled during the run (signatures before, after): {grown}"
    assert all(count <= 1 for count in after.values()), after  # one type per kernel
    print("ok", len(after))
''')


def test_a_run_after_warm_up_compiles_nothing():
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.startswith("ok")
