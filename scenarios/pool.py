"""Tasks in a process pool that outlives its workers: a worker that dies (os._exit, a signal,
a crash in native code) breaks a ``ProcessPoolExecutor`` and fails every unfinished future
with ``BrokenProcessPool``. :func:`run_tasks` then runs each unfinished task alone in a
fresh pool, so that only the task that kills its process is reported as dead and the
others still run. Also the start method and the per-worker set-up the runner uses."""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

__all__ = ["run_tasks", "start_method", "worker_init"]


def worker_init() -> None:
    # one thread per worker: the workers are the parallelism
    # (set before anything imports torch: a checkpoint driver's torch then uses one thread)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def start_method() -> str:
    """``fork`` where it is safe and available (fast: nothing is imported again), else
    ``spawn`` (torch in the parent may hold threads that a forked child would inherit
    half-way). ``SCENARIOS_START_METHOD`` overrides."""
    method = os.environ.get("SCENARIOS_START_METHOD")
    if method:
        return method
    if "fork" in multiprocessing.get_all_start_methods() and "torch" not in sys.modules:
        return "fork"
    return "spawn"


def _round(tasks: list, run: Callable, workers: int, ctx, initializer, done: Callable[[Any], None]) -> list:
    """Run ``tasks`` in one pool, each result to ``done``; the tasks lost to a broken pool."""
    lost = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=initializer) as pool:
        futures = {pool.submit(run, task): task for task in tasks}
        for fut in as_completed(futures):
            try:
                result = fut.result()
            except BrokenProcessPool:
                lost.append(futures[fut])
                continue
            done(result)
    return lost


def run_tasks(tasks: list, run: Callable, workers: int, ctx, initializer, done: Callable[[Any], None],
              died: Callable[[Any], Any]) -> None:
    """``done(run(task))`` for every task, in ``workers`` processes of context ``ctx``; a task
    whose process dies gives ``done(died(task))`` instead."""
    for task in _round(tasks, run, workers, ctx, initializer, done):
        if _round([task], run, 1, ctx, initializer, done):
            done(died(task))
