"""Rollout collection on a Ray cluster: `RayCollector`, a `Collector` whose sub-envs live in
Ray actors on any node of the cluster.

    import ray, agents
    from agents.distributed import ray_collector_factory
    ray.init()                                           # or ray.init("auto"), ray.init("ray://head:10001")
    agents.train("CartPole-v1", "hybrid", seed=0, steps=100_000,
                 make_collector=ray_collector_factory(workers=4))

How it works. The run's `num_envs` sub-envs are split over `workers` actors (`EnvWorker`).
Each actor builds its own vector env inside its process from the env id and keyword
arguments (batched where the env registers a SAME_STEP vector entry point, else
Gymnasium's `SyncVectorEnv`); no env object is ever pickled (a pymunk space cannot be).
The learner keeps the policy: at every step it sends each actor its slice of the actions
and gathers the observations with one `ray.get` on the step's list of results. So
`agent.act` (observation normalisation, gSDE noise, log-probabilities) runs exactly as with
the local collector, and the algorithms do not change: `RayVectorEnv` is the actors seen as
one Gymnasium `VectorEnv`, and `RayCollector` is `VectorEnvCollector` stepping it, with the
same rollout bookkeeping. The price is one round trip per env step (about a millisecond);
`bench/bench_ray.py` measures it.

Seeds. Sub-env j of worker w is reset with a seed derived from (run seed, w, j) by numpy's
`SeedSequence`: no two sub-envs share a seed, and a run is reproducible for a given worker
count (another worker count gives other seeds, so another run).

Failures. Actors are restarted by Ray (`max_restarts`). When a worker dies, the rollout in
progress is thrown away, every sub-env is reset with fresh seeds (run seed, w, j, recovery
number) once the actor is back, and the rollout is collected again; the log says so, and
`describe()`, which the checkpoint records, counts the restarts.

Imports `ray` (the `drivesim[ray]` extra); nothing else in `agents` imports this module.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
import ray

from .rollout import ActFn, Rollout, VectorEnvCollector, make_vector_env


def sub_env_seeds(run_seed: int | None, worker: int, count: int, recovery: int = 0) -> list[int | None]:
    """The reset seeds of worker `worker`'s `count` sub-envs (None: unseeded)."""
    if run_seed is None:
        return [None] * count
    tail = [recovery] if recovery else []
    return [int(np.random.SeedSequence([int(run_seed) & (2**64 - 1), worker, j, *tail]).generate_state(1)[0]) for j in range(count)]


class EnvWorker:
    """One Ray actor's share of the sub-envs (run as `ray.remote(EnvWorker)`). `imports`
    are modules to import first, e.g. those that register the env id with Gymnasium."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, imports: Sequence[str] = (),
                 vectorization: str = "auto"):
        for module in imports:
            importlib.import_module(module)
        self.envs = make_vector_env(env_id, env_kwargs, num_envs, vectorization)

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.envs.single_observation_space, self.envs.single_action_space

    def reset(self, seeds: list[int | None]) -> np.ndarray:
        obs, _ = self.envs.reset(seed=seeds)
        return obs

    def step(self, actions: np.ndarray):
        """(obs, rewards, terminated, truncated, final_obs): final_obs is obs with the final
        observation in the rows where an episode ended."""
        obs, rewards, terminated, truncated, info = self.envs.step(actions)
        final = np.array(obs, copy=True)
        for i in np.flatnonzero(terminated | truncated):
            final[i] = info["final_obs"][i]
        return obs, rewards, terminated, truncated, final

    def where(self) -> dict[str, Any]:
        """This actor's process id and Ray node id."""
        return {"pid": os.getpid(), "node": ray.get_runtime_context().get_node_id()}

    def close(self) -> None:
        self.envs.close()


class WorkerLost(RuntimeError):
    """An env worker's process died (the actor may be restarting)."""

    def __init__(self, worker: int | None, cause: Exception):
        super().__init__(f"env worker {worker if worker is not None else '?'} died: {type(cause).__name__}")
        self.worker = worker
        self.cause = cause


class RayVectorEnv(gym.vector.VectorEnv):
    """`num_envs` sub-envs spread over `workers` Ray actors, as one SAME_STEP vector env.
    `reset(seed=s)` seeds the sub-envs by `sub_env_seeds`; a dead worker raises `WorkerLost`."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, workers: int,
                 imports: Sequence[str] = (), max_restarts: int = 3, vectorization: str = "auto"):
        if not 1 <= workers <= num_envs:
            raise ValueError(f"workers={workers}: need 1 <= workers <= num_envs ({num_envs})")
        self.num_envs = num_envs
        self.shares = [len(part) for part in np.array_split(np.arange(num_envs), workers)]
        self.bounds = np.cumsum([0, *self.shares])
        actor = ray.remote(num_cpus=1, max_restarts=max_restarts, max_task_retries=0)(EnvWorker)
        self.workers = [actor.options(scheduling_strategy="SPREAD").remote(env_id, env_kwargs, n, tuple(imports), vectorization)
                        for n in self.shares]
        self._ids = {w._actor_id.hex(): i for i, w in enumerate(self.workers)}
        obs_space, act_space = self._gather([self.workers[0].spaces.remote()])[0]
        self.single_observation_space, self.single_action_space = obs_space, act_space
        self.observation_space = gym.vector.utils.batch_space(obs_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(act_space, num_envs)
        self.run_seed: int | None = None
        self.recoveries = 0
        self.steps = 0  # vector steps since construction

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.run_seed = int(seed)
        refs = [w.reset.remote(sub_env_seeds(self.run_seed, i, n, self.recoveries))
                for i, (w, n) in enumerate(zip(self.workers, self.shares))]
        return np.concatenate(self._gather(refs)), {}

    def step(self, actions):
        actions = np.asarray(actions)
        refs = [w.step.remote(actions[a:b]) for w, a, b in zip(self.workers, self.bounds[:-1], self.bounds[1:])]
        obs, rewards, terminated, truncated, final = (np.concatenate(part) for part in zip(*self._gather(refs)))
        self.steps += 1
        return obs, rewards, terminated, truncated, {"final_obs": final}

    def _gather(self, refs: list) -> list:
        try:
            return ray.get(refs)
        except ray.exceptions.RayActorError as err:
            raise WorkerLost(self._ids.get(getattr(err, "actor_id", None) or ""), err) from err

    def where(self) -> list[dict[str, Any]]:
        """Each worker's process id and Ray node id."""
        return self._gather([w.where.remote() for w in self.workers])

    def close_extras(self, **kwargs) -> None:
        try:
            ray.get([w.close.remote() for w in self.workers], timeout=30)
        except (ray.exceptions.RayError, TimeoutError):
            pass  # a dead worker has nothing left to close
        for w in self.workers:
            ray.kill(w, no_restart=True)


class RayCollector(VectorEnvCollector):
    """`VectorEnvCollector` over a `RayVectorEnv`; collects a rollout again after a worker
    died (see the module docstring). `log` gets one line per recovery (default: stderr)."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, seed: int, workers: int = 2,
                 imports: Sequence[str] = (), max_restarts: int = 3, log: Callable[[str], None] | None = None,
                 restart_timeout: float = 300.0):
        self.max_restarts = max_restarts
        self.restart_timeout = restart_timeout
        self.restarts = 0
        self.log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        envs = RayVectorEnv(env_id, env_kwargs, num_envs, workers, imports, max_restarts)
        super().__init__(env_id, env_kwargs, num_envs, seed, envs=envs)

    def collect(self, act: ActFn, n_steps: int) -> Rollout:
        while True:
            start = self.envs.steps
            try:
                return super().collect(act, n_steps)
            except WorkerLost as lost:
                self._recover(lost, self.envs.steps - start)

    def _recover(self, lost: WorkerLost, steps_lost: int) -> None:
        self.restarts += 1
        if self.restarts > self.max_restarts * len(self.envs.workers):
            raise RuntimeError(f"{lost}; {self.restarts - 1} restarts already, giving up") from lost.cause
        self.envs.recoveries += 1
        deadline = time.monotonic() + self.restart_timeout
        while True:
            try:
                obs, _ = self.envs.reset()
                break
            except WorkerLost as again:  # "unavailable" while Ray restarts the actor; "died" for good
                if not isinstance(again.cause, ray.exceptions.ActorUnavailableError) or time.monotonic() > deadline:
                    raise RuntimeError(f"{lost}, and Ray could not restart it ({again.cause})") from again.cause
                time.sleep(0.5)
        self._obs = obs
        self._episode_start[:] = True
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        self.log(f"ray: {lost}; Ray restarted it (restart {self.restarts}); every sub-env reset with fresh seeds, "
                 f"the rollout collected again ({steps_lost} steps x {self.num_envs} envs of it thrown away)")

    def describe(self) -> dict[str, Any]:
        return {"kind": "ray", "workers": len(self.envs.workers), "envs_per_worker": list(self.envs.shares),
                "restarts": self.restarts}

    def where(self) -> list[dict[str, Any]]:
        """Each env worker's process id and Ray node id."""
        return self.envs.where()


def ray_collector_factory(workers: int, imports: Sequence[str] = (), max_restarts: int = 3,
                          log: Callable[[str], None] | None = None) -> Callable[..., RayCollector]:
    """A `make_collector` for `agents.train`: (env_id, env_kwargs, num_envs, seed, vectorization)
    -> RayCollector. The config's vectorization is not used: the actors are the parallelism,
    each stepping its sub-envs in its own process (batched where the env has it)."""

    def make(env_id: str, env_kwargs: dict[str, Any] | None, num_envs: int, seed: int, vectorization: str = "sync") -> RayCollector:
        return RayCollector(env_id, env_kwargs, num_envs, seed, workers=workers, imports=imports, max_restarts=max_restarts, log=log)

    make.workers = workers  # type: ignore[attr-defined]
    return make


__all__ = ["RayCollector", "RayVectorEnv", "EnvWorker", "WorkerLost", "ray_collector_factory", "sub_env_seeds"]
