"""Where runs execute: this process, a pool of local processes (default), or a Ray cluster.

Every engine hands each finished record back to the main process, which saves it at once
(`ResultStore.save_run`), so an interrupted sweep loses only the runs in flight. A run that raises
is reported (key and error) and not saved, so ``--resume`` retries it.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from experiments.spec import RunSpec, UsageError
from experiments.store import ResultStore

ENGINES = ("local", "ray")
Execute = Callable[[RunSpec], dict[str, Any]]
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass
class SweepOutcome:
    """What a sweep did: runs executed now, runs skipped as already finished, and failures."""

    executed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)


def _guarded(execute: Execute, spec: RunSpec) -> tuple[str, Any]:
    try:
        return "ok", execute(spec)
    except Exception as exc:  # one bad run must not end the sweep
        return "error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def check_engine(engine: str, workers: int | None) -> None:
    """Fail fast on an unknown engine or a worker count below 1."""
    if engine not in ENGINES:
        raise UsageError(f"--engine: got {engine!r}; allowed: {', '.join(ENGINES)}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers: got {workers}; allowed: an integer >= 1")


def run_specs(specs: Sequence[RunSpec], store: ResultStore, execute: Execute, *, workers: int | None = None,
              engine: str = "local", resume: bool = False, ray_address: str | None = None,
              progress: bool = True) -> SweepOutcome:
    """Run every spec not already finished (with ``resume``), saving each record as it arrives."""
    check_engine(engine, workers)
    workers = default_workers() if workers is None else workers
    outcome = SweepOutcome()
    done = store.finished_keys() if resume else set()
    todo = []
    for spec in specs:
        (outcome.skipped if spec.key in done else todo).append(spec)
    outcome.skipped = [s.key for s in outcome.skipped]
    if not todo:
        return outcome
    bar = tqdm(total=len(todo), desc="runs", unit="run", disable=not progress)

    def finish(spec: RunSpec, result: tuple[str, Any]) -> None:
        status, value = result
        if status == "ok":
            store.save_run(value)
            outcome.executed.append(spec.key)
        else:
            outcome.errors[spec.key] = value
            tqdm.write(f"run {spec.key} failed: {value.splitlines()[0]}")
        bar.update(1)

    try:
        if engine == "ray":
            _run_ray(todo, execute, finish, workers, ray_address)
        elif workers == 1 or len(todo) == 1:
            for spec in todo:
                finish(spec, _guarded(execute, spec))
        else:
            _run_pool(todo, execute, finish, workers)
    finally:
        bar.close()
    return outcome


def _run_pool(todo: Sequence[RunSpec], execute: Execute, finish: Callable[[RunSpec, Any], None],
              workers: int) -> None:
    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    for var in THREAD_VARS:  # one BLAS thread per worker: the workers are the parallelism
        os.environ.setdefault(var, "1")
    try:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=context) as pool:
            futures: dict[Future, RunSpec] = {pool.submit(_guarded, execute, s): s for s in todo}
            handled: set[Future] = set()
            try:
                pending = set(futures)
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for future in finished:
                        handled.add(future)
                        finish(futures[future], future.result())
            except BaseException:
                # interrupted: drop the queued runs, let the running ones end (on Ctrl-C the workers
                # are interrupted too), keep any that still finished, then stop
                for future in futures:
                    future.cancel()
                pool.shutdown(wait=True)
                for future, spec in futures.items():
                    if future not in handled and future.done() and not future.cancelled() and \
                            future.exception() is None:
                        finish(spec, future.result())
                raise
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def _run_ray(todo: Sequence[RunSpec], execute: Execute, finish: Callable[[RunSpec, Any], None], workers: int,
             address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise UsageError("--engine: got 'ray' but Ray is not installed in this Python; allowed: local, or install "
                         "Ray (pip install 'ray>=2.9', or the [ray] extra's own venv, see docs/rl.md)") from exc
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, ignore_reinit_error=True, log_to_driver=False, include_dashboard=False)
    try:
        remote = ray.remote(num_cpus=1)(_guarded)
        refs = {remote.remote(execute, spec): spec for spec in todo}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                finish(refs[ref], ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()
