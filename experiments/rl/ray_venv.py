"""Create (or verify) the Ray RLlib virtual environment: ``python -m experiments.rl.ray_venv create``.

RLlib pins its own gymnasium (1.2.2 for ray 2.5x/2.6x) while the main environment may run a newer
one, so RLlib gets a venv of its own. It is a plain venv (no ``--system-site-packages``: that fails
when the project itself lives in a venv, and would mix two gymnasium versions), filled in three steps:

1. ``pip install torch==2.13.0`` first, so that nothing else pulls another (CUDA) torch build;
2. this repository, editable, with the ``ray``, ``rl`` and ``test`` extras (torch pinned again);
3. a smoke check: import ray, RLlib's PPO, torch, swarm_env (from this checkout) and build the
   RLlib view of the toy scenario once.

Re-running it on an existing venv verifies the venv and updates the install (pip no-ops when
everything is satisfied); ``check`` runs only the smoke check. Only the standard library is
imported here, so it runs on a fresh machine before anything is installed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_PATH = REPO / ".venv-ray"
TORCH = "torch==2.13.0"  # the local CPU build on the dev machine; any other request can pull a CUDA build
EXTRAS = "ray,rl,test"  # test: the RLlib tests run with this venv's python
MIN_PYTHON = (3, 11)
COMMAND = "python -m experiments.rl.ray_venv create"

SMOKE = """
import json, sys
import gymnasium, ray, torch
from ray.rllib.algorithms.ppo import PPOConfig
import swarm_env
from experiments.rl.rllib_train import make_rllib_env
env = make_rllib_env({"scenario": "toy", "max_periods": 2, "message_size": 8, "seed": 0})
obs, _ = env.reset(seed=0)
assert set(obs) == set(env.possible_agents), sorted(obs)
print(json.dumps({"python": sys.version.split()[0], "ray": ray.__version__, "gymnasium": gymnasium.__version__,
                  "torch": torch.__version__, "swarm_env": swarm_env.__file__, "ppo": PPOConfig.__module__}))
"""


class SetupError(RuntimeError):
    """A step of the setup failed; the message names the step and what to do."""


def venv_python(path: Path) -> Path:
    return path / "bin" / "python"


def _run(step: str, cmd: list[str], hint: str = "") -> None:
    print(f"[ray-venv] {step}: {' '.join(cmd)}", flush=True)
    try:
        rc = subprocess.run(cmd, check=False).returncode
    except OSError as err:
        raise SetupError(f"{step}: cannot run {cmd[0]!r} ({err}){hint}") from err
    if rc != 0:
        raise SetupError(f"{step}: `{' '.join(cmd)}` exited with status {rc} (its output is above){hint}")


def _site_packages_shared(path: Path) -> bool:
    cfg = path / "pyvenv.cfg"
    for line in cfg.read_text().splitlines():
        key, _, value = line.partition("=")
        if key.strip() == "include-system-site-packages":
            return value.strip().lower() == "true"
    return False


def ensure_venv(path: Path, python: str) -> None:
    """Create a plain venv at ``path``, or check that the one there is usable."""
    if path.exists():
        if not (path / "pyvenv.cfg").is_file() or not venv_python(path).exists():
            raise SetupError(f"path: {str(path)!r} exists and is not a virtual environment (no pyvenv.cfg or "
                             "bin/python); allowed: a new path or a venv this command created")
        if _site_packages_shared(path):
            raise SetupError(f"path: {str(path)!r} was created with --system-site-packages, so it mixes the system's "
                             "gymnasium with RLlib's; allowed: remove it (rm -r) and re-run, or pick another --path")
        print(f"[ray-venv] venv: {path} exists; verifying and updating it", flush=True)
    else:
        _run("venv", [python, "-m", "venv", str(path)],
             " — on Debian/Ubuntu install python3-venv (apt install python3.11-venv), or pass --python")
    probe = subprocess.run([str(venv_python(path)), "-c", "import sys; print(*sys.version_info[:2])"],
                           capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        raise SetupError(f"venv: {venv_python(path)} does not run ({probe.stderr.strip()}); remove {path} and re-run")
    version = tuple(int(x) for x in probe.stdout.split())
    if version < MIN_PYTHON:
        raise SetupError(f"python: the venv runs Python {'.'.join(map(str, version))}; allowed: >= "
                         f"{'.'.join(map(str, MIN_PYTHON))} (pass --python python3.11 and a new --path)")


def install(path: Path, torch: str = TORCH, quiet: bool = False) -> None:
    """torch first (pinned), then this repository editable with the ray and rl extras (torch pinned again)."""
    pip = [str(venv_python(path)), "-m", "pip", "install", *(["-q"] if quiet else [])]
    _run("torch", [*pip, torch], f" — the pin {torch!r} must be installable here (--torch to change it)")
    _run("project", [*pip, "-e", f"{REPO}[{EXTRAS}]", torch],
         f" — pip could not install swarmcontrol[{EXTRAS}] from {REPO} next to {torch}")


def smoke_check(path: Path) -> dict[str, str]:
    """Import ray, RLlib's PPO and this checkout's swarm_env in the venv; the versions found."""
    cmd = [str(venv_python(path)), "-c", SMOKE]
    print(f"[ray-venv] check: {venv_python(path)} -c <import ray, PPO, swarm_env; toy env reset>", flush=True)
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False)
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-8:])
        raise SetupError(f"check: the smoke check failed in {path}:\n{tail}\nre-run `{COMMAND}` to repair the install")
    found = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(found["swarm_env"]).resolve().parents[1] != REPO:
        raise SetupError(f"check: the venv imports swarm_env from {found['swarm_env']}, not this checkout {REPO}; "
                         f"re-run `{COMMAND}` from this checkout")
    return found


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m experiments.rl.ray_venv", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name, text in (("create", "create the venv (or verify and update it), then run the smoke check"),
                       ("check", "only the smoke check")):
        s = sub.add_parser(name, help=text)
        s.add_argument("--path", type=Path, default=DEFAULT_PATH, help=f"the venv (default {DEFAULT_PATH})")
        if name == "create":
            s.add_argument("--python", default=sys.executable, help="interpreter that creates the venv (this one)")
            s.add_argument("--torch", default=TORCH, help=f"torch requirement installed first ({TORCH})")
            s.add_argument("--quiet", action="store_true", help="pip -q")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    path = args.path.absolute()
    start = time.perf_counter()
    try:
        if args.command == "create":
            ensure_venv(path, args.python)
            install(path, torch=args.torch, quiet=args.quiet)
        elif not venv_python(path).exists():
            raise SetupError(f"path: no venv at {str(path)!r}; create it with `{COMMAND} --path {path}`")
        found = smoke_check(path)
    except SetupError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    versions = ", ".join(f"{k} {found[k]}" for k in ("python", "ray", "gymnasium", "torch"))
    print(f"[ray-venv] ready in {time.perf_counter() - start:.0f} s: {venv_python(path)} ({versions})")
    print(f"[ray-venv] train: {venv_python(path)} -m experiments.train --engine rllib --scenario toy "
          "--iterations 2 --out runs/rllib")
    return 0


if __name__ == "__main__":
    sys.exit(main())
