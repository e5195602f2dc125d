"""`--ray ADDRESS` and `--workers N`: the CLI's training, evaluation, validation and
regression work on a Ray cluster.

- ``local``: a Ray instance started in this process with this machine's cores (bound to
  the loopback interface: nothing from outside can join it).
- ``auto``: the cluster that ``ray start --head`` started on this node (or the one that
  ``RAY_ADDRESS`` names).
- ``ray://HOST:PORT``: a remote cluster through Ray Client (the head's client server,
  port 10001 by default); ``HOST:PORT`` joins a cluster's GCS directly.

Training collects rollouts with :class:`agents.distributed.RayCollector` (env actors);
held-out lap trials, evaluation episodes, ``validate`` runs and ``regress`` runs are Ray
tasks gathered with ``ray.wait`` as they finish. Every worker process gets
:data:`WORKER_ENV` through Ray's ``runtime_env``. Nothing imports Ray unless ``--ray`` is
given.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from typing import Any, Callable, Iterable, Iterator, Sequence

from drivesim_cli import CLIError

#: environment of every Ray worker process: headless SDL (highway-env's pygame), and one
#: thread per worker, as in the local process pools (the workers are the parallelism)
WORKER_ENV = {"SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}
#: modules a worker imports to register the env ids (as the CLI does in its own process)
ENV_MODULES = ("drivesim", "scenarios")
_ADDRESS = re.compile(r"^(local|auto|ray://[^\s:/]+:\d+|[^\s:/]+:\d+)$")
_TASK_RETRIES = 3  # a task whose worker process died is run again this many times


def add_ray_arguments(parser, workers_help: str | None = None) -> None:
    """--ray ADDRESS, and --workers N unless the command has its own (`workers_help=None`)."""
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run on Ray: 'local' (a Ray instance in this process, this machine's cores), 'auto' "
                             "(the cluster of `ray start --head` on this node, or RAY_ADDRESS) or 'ray://HOST:PORT' (Ray Client)")
    if workers_help:
        parser.add_argument("--workers", type=int, metavar="N", help=workers_help)


def check_workers(args, cap: int | None = None, what: str = "workers") -> None:
    """--workers is for --ray only (on commands whose --workers exists only for Ray), >= 1, <= cap."""
    if args.workers is None:
        return
    if args.ray is None:
        raise CLIError("--workers needs --ray ADDRESS")
    if args.workers < 1:
        raise CLIError("--workers must be at least 1")
    if cap is not None and args.workers > cap:
        raise CLIError(f"--workers {args.workers}: more {what} than the run's {cap} envs (num_envs); give at most {cap}")


class RaySession:
    """A connection to a Ray cluster and the CLI's work on it."""

    def __init__(self, ray, address: str):
        self.ray = ray
        self.address = address

    @property
    def cpus(self) -> int:
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def workers(self, requested: int | None, cap: int | None = None) -> int:
        """--workers, else the cluster's CPUs (at most `cap`)."""
        n = requested if requested is not None else self.cpus
        return max(1, min(n, cap)) if cap is not None else max(1, n)

    # -- training -----------------------------------------------------------------
    def collector(self, workers: int, log: Callable[[str], None]):
        from agents.distributed import ray_collector_factory

        if workers > self.cpus:  # every step needs every worker: one left waiting for a CPU would hang the run
            raise CLIError(f"--workers {workers}: each env worker takes a CPU and the Ray cluster has {self.cpus}")
        return ray_collector_factory(workers, imports=importable(ENV_MODULES), log=log)

    # -- tasks --------------------------------------------------------------------
    def as_completed(self, fn: Callable, arg_tuples: Iterable[tuple], max_in_flight: int | None = None,
                     num_cpus: float = 1) -> Iterator[tuple[int, Any]]:
        """(index, fn(*args)) for each tuple of `arg_tuples`, each a Ray task, as they finish;
        at most `max_in_flight` (default: the cluster's CPUs) submitted at once. `num_cpus=0`
        for tasks that run while idle actors hold the CPUs (spread over the nodes)."""
        ray = self.ray
        options: dict[str, Any] = {"num_cpus": num_cpus, "max_retries": _TASK_RETRIES}
        if not num_cpus:
            options["scheduling_strategy"] = "SPREAD"
        remote = ray.remote(**options)(fn)
        todo = iter(enumerate(arg_tuples))
        limit = max(1, max_in_flight or self.cpus)
        pending: dict[Any, int] = {}

        def submit() -> None:
            for i, args in todo:
                pending[remote.remote(*args)] = i
                if len(pending) >= limit:
                    return

        submit()
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(done[0])
            submit()
            yield index, ray.get(done[0])

    def map(self, fn: Callable, arg_tuples: Sequence[tuple], max_in_flight: int | None = None, num_cpus: float = 1) -> list:
        """[fn(*args) for args in arg_tuples], as Ray tasks, in order."""
        out: list = [None] * len(arg_tuples)
        for i, value in self.as_completed(fn, arg_tuples, max_in_flight, num_cpus):
            out[i] = value
        return out

    def mapper(self, max_in_flight: int | None = None) -> Callable[[Callable, Sequence[tuple]], Iterator]:
        """The `mapper` of `scenarios.runner.run_suite` and `agents.validate.run_validation`:
        (fn, arg tuples) -> fn's results as they finish."""
        return lambda fn, arg_tuples: (value for _, value in self.as_completed(fn, arg_tuples, max_in_flight))

    # -- evaluation ---------------------------------------------------------------
    def lap_trials(self, policy, tracks: Sequence[str], env_id: str, env_kwargs: dict[str, Any]) -> list:
        """`drivesim.evaluation.lap_trials` with the tracks spread over Ray tasks (same order).
        Run from a training callback, while the env actors (idle then) hold the CPUs."""
        ref = self.ray.put(policy)
        chunks = _chunks(list(tracks), self.cpus)
        parts = self.map(_lap_trials_task, [(ref, c, env_id, env_kwargs) for c in chunks], num_cpus=0)
        return [trial for part in parts for trial in part]

    def drive(self, policy, env_id: str, env_kwargs: dict[str, Any], seeds: Sequence[int]) -> list:
        """One `drivesim.evaluation.drive` episode per seed, spread over Ray tasks (same order)."""
        ref = self.ray.put(policy)
        chunks = _chunks(list(seeds), self.cpus)
        return [ep for part in self.map(_drive_task, [(ref, env_id, env_kwargs, c) for c in chunks]) for ep in part]

    def drive_jobs(self, policy, jobs: Sequence[tuple[str, dict[str, Any], int]]) -> list:
        """One `drivesim.evaluation.drive` episode per (env id, settings, seed) job (e.g. one
        held-out track each), spread over Ray tasks (same order)."""
        ref = self.ray.put(policy)
        chunks = _chunks(list(jobs), self.cpus)
        return [ep for part in self.map(_drive_jobs_task, [(ref, c) for c in chunks]) for ep in part]

    def evaluate(self, policy, episodes: int, seed: int, env_id: str | None, env_kwargs: dict | None):
        """`agents.evaluate` with the episodes spread over Ray tasks: episode i is still reset
        with seed + i, so the returns are the local ones."""
        import numpy as np

        ref = self.ray.put(policy)
        chunks = _chunks(list(range(episodes)), self.cpus)
        parts = self.map(_evaluate_task, [(ref, len(c), seed + c[0], env_id, env_kwargs) for c in chunks])
        return np.concatenate(parts)


def _chunks(items: list, cpus: int) -> list[list]:
    """About four tasks per CPU: enough to balance uneven runs, not so small that Ray's
    per-task overhead shows."""
    size = max(1, math.ceil(len(items) / (4 * cpus)))
    return [items[i:i + size] for i in range(0, len(items), size)]


def _lap_trials_task(policy, tracks: list[str], env_id: str, env_kwargs: dict[str, Any]) -> list:
    from drivesim.evaluation import lap_trials

    return lap_trials(lambda env: policy, tracks, env_id=env_id, **env_kwargs)


def _drive_task(policy, env_id: str, env_kwargs: dict[str, Any], seeds: list[int]) -> list:
    import gymnasium as gym

    import drivesim  # noqa: F401 - registers the ids
    from drivesim.evaluation import drive

    env = gym.make(env_id, **env_kwargs)
    try:
        return [drive(env, policy, seed=s)[0] for s in seeds]
    finally:
        env.close()


def _drive_jobs_task(policy, jobs: list[tuple[str, dict[str, Any], int]]) -> list:
    return [ep for env_id, kwargs, seed in jobs for ep in _drive_task(policy, env_id, kwargs, [seed])]


def _evaluate_task(policy, episodes: int, seed: int, env_id: str | None, env_kwargs: dict | None):
    import agents

    for module in importable(ENV_MODULES):
        __import__(module)
    return agents.evaluate(policy, episodes=episodes, seed=seed, env_id=env_id, env_kwargs=env_kwargs)


def importable(modules: Sequence[str]) -> tuple[str, ...]:
    import importlib.util

    return tuple(m for m in modules if importlib.util.find_spec(m) is not None)


@contextlib.contextmanager
def session(address: str | None, num_cpus: int | None = None) -> Iterator[RaySession | None]:
    """Connect to Ray at `address` for the duration (None: no Ray, nothing imported). A
    process already connected (a test, a notebook) keeps its connection."""
    if address is None:
        yield None
        return
    if not _ADDRESS.match(address):
        raise CLIError(f"--ray {address!r}: give 'local', 'auto', 'ray://HOST:PORT' or HOST:PORT")
    if address == "local":
        # read by Ray at import: a local instance binds to loopback, as nothing else joins it
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise CLIError("--ray needs Ray: pip install 'drivesim[ray]' (scripts/setup.sh installs it)") from None
    if ray.is_initialized():
        yield RaySession(ray, address)
        return
    kwargs: dict[str, Any] = {"runtime_env": {"env_vars": dict(WORKER_ENV)}}
    if address == "local":
        kwargs.update(address="local", num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False)
    else:
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as err:
        raise CLIError(f"--ray {address}: cannot connect: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}") from None
    try:
        yield RaySession(ray, address)
    finally:
        ray.shutdown()
