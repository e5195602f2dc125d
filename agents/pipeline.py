"""Collecting while learning (config ``collection = "overlapped"``): a collector process steps
the envs with the policy of the previous update while this process learns, so that the two
use both cores. It pays only where the second core is idle: where the cores are shared (as
the benchmarks' machine's are, per session) the two processes split one share and add their
own costs, and the sequential loop is faster (bench/RESULTS.md); no preset sets it.

    learner (this process)               collector process (its own copy of the policy)
                                         R_0 with theta_0
    learn theta_1 from R_0               R_1 with theta_0
    learn theta_2 from R_1               R_2 with theta_1
    learn theta_{k+1} from R_k           R_{k+1} with theta_k

Policy lag, explicitly one rollout. R_k was collected by theta_{k-1} (R_0 and R_1 by
theta_0) while the learner starts its update from theta_k. The rollout records the log-
probabilities of the policy that sampled its actions (``extras["logp"]``, computed in the
collector), so eq. 21's ratio pi_theta / pi_old, and PPO's, are against the behaviour
policy, as the algorithms already compute them: an update starts at ratio
pi_theta_k / pi_theta_{k-1} instead of 1, and the clip bounds the step from the policy
that collected. Nothing else in the update changes.

Observation statistics: the collector's copy normalises and updates the running mean/std
as `Agent.act` does in-process; each rollout comes back with the statistics as they were at
its end, and `collect` loads them into the learner's agent (what `act` would have left
there), so updates, evaluations and checkpoints use them as in sequential mode.

Determinism: the schedule is fixed (rollout k is always collected by theta_{k-1}), both
processes are seeded from the run's seed, and nothing depends on timing: the same seed gives
the same run, in another process too. It is not the sequential mode's run (R_0 is; then the
lag changes every update); ``collection = "sequential"`` (the default) keeps that one.

The collector process is forked (spawned where there is no fork, and then it imports the
modules of the env id's entry points, so that e.g. a ``drivesim/`` id is registered there
too); weights and rollouts go through a pipe as numpy arrays. It ignores SIGINT: the learner handles an
interrupt and closes it.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import pickle
import signal
import traceback
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from .rollout import ActFn, Collector, Rollout, VectorEnvCollector

START_METHOD = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
"""fork where there is one: no re-import of the caller's main module (``spawn`` runs an
unguarded script again) and no start-up cost; torch on CPU is fork-safe (its DataLoader
workers are forked so). ``spawn`` elsewhere."""

SHUTDOWN_SECONDS = 10.0
"""How long `close` waits for the collector to finish its rollout in flight and exit."""


def policy_arrays(agent) -> dict[str, np.ndarray]:
    """The actor's weights as numpy arrays (what the collector's copy needs)."""
    return {k: v.detach().numpy().copy() for k, v in agent.actor.state_dict().items()}


def entry_point_modules(env_id: str) -> list[str]:
    """The modules to import in a fresh process so that `env_id` is registered there."""
    module, _, bare = env_id.rpartition(":")
    spec = gym.spec(bare)
    modules = [module] if module else []
    for entry in (spec.entry_point, getattr(spec, "vector_entry_point", None)):
        name = entry.split(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", None)
        if name and name not in modules:
            modules.append(name)
    return modules


def _collector_main(conn, learner_end, modules: list[str], env_id: str, env_kwargs: dict[str, Any], cfg, algo: str,
                    seed: int) -> None:
    """The collector process: make the envs and a copy of the agent, then serve requests
    ("collect", actor weights, obs statistics or None, n_steps) until ("close",) or until
    the learner is gone. `learner_end`: the learner's end of the pipe, which a forked child
    closes (else the learner's death would never reach `conn` as end-of-file)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if learner_end is not None:
        learner_end.close()
    try:
        from .algorithms import make_agent
        from .train import seed_everything

        torch.set_num_threads(1)
        for name in modules:
            importlib.import_module(name)
        seed_everything(seed)  # as the sequential run: its first rollout is the same
        collector = VectorEnvCollector(env_id, env_kwargs, cfg.num_envs, seed, cfg.vectorization)
        agent = make_agent(algo, cfg, collector.observation_space, collector.action_space)
        conn.send(("spaces", collector.observation_space, collector.action_space))
    except BaseException as err:  # noqa: BLE001 - reported to the learner, which raises it
        _send_error(conn, err)
        return
    try:
        while True:
            message = conn.recv()
            if message[0] == "close":
                break
            _, weights, obs_norm, n_steps = message
            agent.actor.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()})
            if obs_norm is not None:
                agent.obs_norm.load_state_dict(obs_norm)
            with torch.inference_mode():
                rollout = collector.collect(agent.act, n_steps)
            conn.send(("rollout", rollout, agent.obs_norm.state_dict()))
    except (EOFError, BrokenPipeError):  # the learner is gone
        pass
    except BaseException as err:  # noqa: BLE001
        _send_error(conn, err)
    finally:
        collector.close()


def _send_error(conn, err: BaseException) -> None:
    text = "".join(traceback.format_exception(err))
    try:
        pickle.dumps(err)
        conn.send(("error", err, text))
    except Exception:  # noqa: BLE001 - an exception that does not pickle goes as text
        conn.send(("error", RuntimeError(f"{type(err).__name__}: {err}"), text))


class CollectorProcessError(RuntimeError):
    """The collector process died or failed without saying why."""


class OverlappedCollector(Collector):
    """A `Collector` whose envs and policy copy live in a collector process that collects the
    next rollout while the learner learns from this one (see the module). `attach(agent)`
    gives it the learner's agent: `collect` sends that agent's current actor weights with
    the request for the next rollout and loads each rollout's observation statistics into
    it; the `act` argument is not called (the collector's copy acts)."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any] | None, cfg, algo: str, seed: int):
        self.num_envs = cfg.num_envs
        self.agent = None
        self._in_flight = False
        modules = entry_point_modules(env_id)
        ctx = mp.get_context(START_METHOD)
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_collector_main, name="drivesim-collector", daemon=True,
                                    args=(child, self._conn if START_METHOD == "fork" else None, modules, env_id, dict(env_kwargs or {}), cfg, algo, seed))
        self._process.start()
        child.close()
        try:
            _, self.observation_space, self.action_space = self._receive("spaces")
        except BaseException:
            self.close()
            raise

    def attach(self, agent) -> None:
        self.agent = agent

    def collect(self, act: ActFn, n_steps: int) -> Rollout:
        if self.agent is None:
            raise RuntimeError("OverlappedCollector.collect before attach(agent)")
        if not self._in_flight:  # the first rollout, with the agent's own statistics
            self._request(n_steps, self.agent.obs_norm.state_dict())
        _, rollout, obs_norm = self._receive("rollout")
        self._in_flight = False
        self.agent.obs_norm.load_state_dict(obs_norm)
        self._request(n_steps)  # the next one, by the policy as it is before this update
        return rollout

    def _request(self, n_steps: int, obs_norm: dict | None = None) -> None:
        self._conn.send(("collect", policy_arrays(self.agent), obs_norm, n_steps))
        self._in_flight = True

    def _receive(self, kind: str):
        try:
            message = self._conn.recv()
        except (EOFError, ConnectionError):
            self._process.join(1.0)
            raise CollectorProcessError(f"the collector process died (exit code {self._process.exitcode})") from None
        if message[0] == "error":
            err, text = message[1], message[2]
            raise err from CollectorProcessError(f"in the collector process:\n{text}")
        if message[0] != kind:
            raise CollectorProcessError(f"the collector process sent {message[0]!r}, expected {kind!r}")
        return message

    def describe(self) -> dict[str, Any]:
        return {"kind": "local", "workers": 1, "collection": "overlapped"}

    def close(self) -> None:
        if self._process.is_alive():
            try:
                if self._in_flight and self._conn.poll(SHUTDOWN_SECONDS):
                    self._conn.recv()  # the rollout in flight is thrown away
                self._conn.send(("close",))
            except (EOFError, OSError):
                pass
            self._process.join(SHUTDOWN_SECONDS)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(SHUTDOWN_SECONDS)
        self._conn.close()


def make_collector(env_id: str, env_kwargs: dict[str, Any] | None, cfg, algo: str, seed: int, custom=None) -> Collector:
    """The collector a run's config asks for: `custom(env_id, env_kwargs, num_envs, seed,
    vectorization)` if given (e.g. Ray's: collected sequentially), else an
    `OverlappedCollector` for ``collection = "overlapped"``, else a `VectorEnvCollector`."""
    overlapped = getattr(cfg, "collection", "sequential") == "overlapped"
    if custom is not None:
        if overlapped:
            warnings.warn("collection = 'overlapped' applies to the local collector only; this run's collector "
                          "is given, so it collects and learns in turn", RuntimeWarning, stacklevel=3)
        return custom(env_id, env_kwargs, cfg.num_envs, seed, cfg.vectorization)
    if overlapped:
        return OverlappedCollector(env_id, env_kwargs, cfg, algo, seed)
    return VectorEnvCollector(env_id, env_kwargs, cfg.num_envs, seed, cfg.vectorization)
