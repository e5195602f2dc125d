"""The regression runner: run every scenario of a suite on its seeds (in parallel processes),
measure each run, check the success criteria, compare with a baseline, hash trajectories.

Library level: a driver is a spec (see :mod:`scenarios.drivers`); nothing here imports
``agents`` or the CLI.
"""

from __future__ import annotations

import hashlib
import math
import multiprocessing
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Iterable

import numpy as np

from scenarios.drivers import NotApplicable, check_driver, driver_env_settings, driver_name, make_policy
from scenarios.metrics import graded_metrics
from scenarios.pool import run_tasks
from scenarios.pool import start_method as _start_method
from scenarios.pool import worker_init as _worker_init
from scenarios.spec import CRITERIA, METRICS, Scenario, Suite
from scenarios.trajectory import TrajectoryRecorder

HASH_DECIMALS = 6
SAFETY_MAX_STEPS = 100_000


@dataclass
class RunResult:
    scenario: str
    seed: int
    driver: str
    status: str = "pass"  # pass | fail | xfail | xpass | error | n/a (the driver cannot drive this env)
    metrics: dict[str, Any] = field(default_factory=dict)
    criteria_failures: list[str] = field(default_factory=list)
    regressions: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    trajectory_hash: str = ""
    error: str = ""
    wall_time: float = 0.0
    # per-step arrays for the HTML report (run_suite(record=True)); never in the JSON
    trajectory: dict | None = field(default=None, repr=False, compare=False)
    repeat: dict | None = None  # --repeat K: every repeat's hash and status (scenarios.repeat)

    @property
    def nondeterministic(self) -> bool:
        return bool(self.repeat and self.repeat.get("nondeterministic"))

    @property
    def key(self) -> str:
        return f"{self.scenario}/seed={self.seed}"

    @property
    def failed(self) -> bool:
        return self.status in ("fail", "error") or bool(self.regressions) or self.nondeterministic

    @property
    def hash_only(self) -> bool:
        """Failed only because the trajectory hash changed (every metric within tolerance)."""
        return (self.status in ("pass", "xfail", "xpass") and bool(self.regressions)
                and all(r.startswith("trajectory hash changed") for r in self.regressions))

    @property
    def verdict(self) -> str:
        if self.status == "error":
            return "ERROR"
        if self.status == "n/a":
            return "N/A"
        if self.nondeterministic:
            return "NONDETERMINISTIC"
        if self.status == "fail":
            return "FAIL"
        if self.regressions:
            return "REGRESSED"
        return self.status.upper()

    def reasons(self) -> list[str]:
        out = []
        if self.error:
            out.append(self.error.strip().splitlines()[-1])
        if self.status == "xfail":
            out += [f"(expected) {c}" for c in self.criteria_failures]
        else:
            out += self.criteria_failures
        out += self.regressions
        if self.nondeterministic:
            out.append(f"nondeterministic: {len(set(self.repeat['hashes']))} different trajectory hashes in "
                       f"{len(self.repeat['hashes'])} repeats")
        return out

    def to_dict(self) -> dict:
        d = asdict(replace(self, trajectory=None))
        del d["trajectory"]
        d["key"] = self.key
        d["verdict"] = self.verdict
        d["failed"] = self.failed
        return d


@dataclass
class SuiteResult:
    suite: str
    driver: str
    runs: list[RunResult]
    wall_time: float = 0.0
    workers: int = 1
    baseline: str | None = None
    notes: list[str] = field(default_factory=list)
    repeat: dict | None = None  # --repeat K: pass rates, flaky scenarios, nondeterministic runs

    @property
    def failures(self) -> list[RunResult]:
        return [r for r in self.runs if r.failed]

    @property
    def passed(self) -> bool:
        return not self.failures

    def to_dict(self) -> dict:
        return {
            "suite": self.suite,
            "driver": self.driver,
            "passed": self.passed,
            "wall_time": self.wall_time,
            "workers": self.workers,
            "baseline": self.baseline,
            "notes": self.notes,
            "counts": {v: sum(r.verdict == v for r in self.runs)
                       for v in ("PASS", "FAIL", "XFAIL", "XPASS", "ERROR", "REGRESSED", "NONDETERMINISTIC", "N/A")},
            "repeat": self.repeat,
            "failures": [{"run": r.key, "verdict": r.verdict, "reasons": r.reasons()} for r in self.failures],
            "runs": [r.to_dict() for r in self.runs],
        }


# -- trajectory hash ------------------------------------------------------------------

class TrajectoryHasher:
    """sha256 over every step's observation, action and reward, as float64 rounded to
    ``HASH_DECIMALS`` decimals: stable across processes, sensitive to any real change."""

    def __init__(self, decimals: int = HASH_DECIMALS):
        self.decimals = decimals
        self.h = hashlib.sha256()

    def _feed(self, x) -> None:
        a = np.asarray(x, dtype=np.float64).ravel()
        a = np.round(a, self.decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
        self.h.update(len(a).to_bytes(4, "little"))
        self.h.update(a.astype("<f8").tobytes())

    def reset(self, obs) -> None:
        self.h.update(b"R")
        self._feed(obs)

    def step(self, action, obs, reward) -> None:
        self.h.update(b"S")
        self._feed(action)
        self._feed(obs)
        self._feed([reward])

    def hexdigest(self) -> str:
        return self.h.hexdigest()


# -- one run --------------------------------------------------------------------------

def _num(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def check_criteria(scenario: Scenario, metrics: dict) -> list[str]:
    failures = []
    for crit, bound in scenario.criteria.items():
        metric, op, _ = CRITERIA[crit]
        value = metrics.get(metric)
        if value is None:
            what = "no lap completed" if metric == "lap_time" else f"{metric} not measured by this env"
            failures.append(f"{crit} = {bound}: {what}")
            continue
        ok = value >= bound if op == ">=" else value <= bound
        if not ok:
            failures.append(f"{crit} = {bound}: {metric} was {_fmt(value)}")
    return failures


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.3g}"
    return str(v)


def run_scenario(scenario: Scenario, seed: int, driver: Any = "reference", env_overrides: dict | None = None,
                 record: bool = False, on_step: Callable[[Any, int], bool] | None = None) -> RunResult:
    """Run one scenario on one seed with one driver; never raises (errors become ``error``).

    ``record`` keeps the per-step trajectory in ``result.trajectory`` (for the HTML report).
    ``on_step(env, step)`` is called after the reset (step 0) and after every step; a true
    return ends the run there (the clip recorder stops once it has its frames)."""
    from scenarios.registry import make

    name = driver_name(driver)
    result = RunResult(scenario=scenario.name, seed=int(seed), driver=name)
    t0 = time.perf_counter()
    env = None
    try:
        env = make(scenario, **{**driver_env_settings(driver, scenario), **(env_overrides or {})})
        policy = make_policy(driver, env, seed)
        if hasattr(policy, "reset"):
            policy.reset()
        hasher = TrajectoryHasher()
        obs, info = env.reset(seed=int(seed))
        hasher.reset(obs)
        recorder = TrajectoryRecorder(env, keep_rays=record)
        recorder.reset(info, obs)
        stopped = on_step is not None and on_step(env, 0)
        ret = 0.0
        steps = 0
        speeds: list[float] = []
        clearances = [c for c in [_num(info.get("clearance"))] if c is not None]
        car_gaps = [info.get("car_gap")]  # with traffic: the nearest car's gap at every step
        crashed_before = bool(info.get("crashed", False))
        crash_count = 0
        limit = scenario.max_steps or SAFETY_MAX_STEPS
        stop_reason = "step limit"
        terminated = truncated = False
        while steps < limit and not stopped:
            action = np.asarray(policy(obs), dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            ret += float(reward)
            hasher.step(action, obs, reward)
            recorder.step(info, obs)
            s = _num(info.get("speed"))
            if s is not None:
                speeds.append(s)
            c = _num(info.get("clearance"))
            if c is not None:
                clearances.append(c)
            car_gaps.append(info.get("car_gap"))
            crashed = bool(info.get("crashed", False))
            crash_count += crashed and not crashed_before
            crashed_before = crashed
            stopped = on_step is not None and on_step(env, steps)
            if terminated or truncated:
                stop_reason = "terminated" if terminated else "truncated"
                break
            if scenario.stop_after_laps and (info.get("laps") or 0) >= scenario.stop_after_laps:
                stop_reason = f"{scenario.stop_after_laps} lap(s) done"
                break
        lap_times = [float(t) for t in (info.get("lap_times") or [])]
        collisions = info.get("collisions")
        result.metrics = {
            "laps": int(info["laps"]) if info.get("laps") is not None else None,
            "lap_time": min(lap_times) if lap_times else None,
            "lap_times": lap_times,
            "collisions": int(collisions) if collisions is not None else crash_count,
            "progress": _num(info.get("progress")),
            "min_clearance": min(clearances) if clearances else None,
            "return": ret,
            "mean_speed": float(np.mean(speeds)) if speeds else None,
            "steps": steps,
            "sim_time": _num(info.get("time")),
            "min_car_gap": min((g for g in map(_num, car_gaps) if g is not None), default=None),
            "stop_reason": stop_reason,
            **graded_metrics(env, recorder, info),
        }
        if record:
            result.trajectory = recorder.finish()
        result.trajectory_hash = hasher.hexdigest()
        result.criteria_failures = check_criteria(scenario, result.metrics)
        xfail = scenario.expected_to_fail(name)
        if result.criteria_failures:
            result.status = "xfail" if xfail else "fail"
        else:
            result.status = "xpass" if xfail else "pass"
    except NotApplicable as err:  # the driver cannot drive this env: skipped, not an error
        result.status = "n/a"
        result.notes.append(str(err))
    except Exception:  # noqa: BLE001 - a broken run is reported, not raised
        result.status = "error"
        result.error = traceback.format_exc()
    finally:
        if env is not None:
            try:
                env.close()
            except Exception:
                pass
    result.wall_time = time.perf_counter() - t0
    return result


def _run_task(task: tuple) -> RunResult:
    scenario, seed, driver, overrides, *record = task
    return run_scenario(scenario, seed, driver, overrides, record=bool(record and record[0]))


def _cost(task: tuple) -> float:
    """A rough guess of a run's wall time, to start the longest first."""
    sc = task[0]
    steps = sc.max_steps or sc.env_kwargs.get("max_steps") or 2000
    return steps * (20.0 if sc.family == "highway-env" else 1.0)


def _preload(suite: Suite) -> None:
    families = {sc.family for sc in suite.scenarios}
    try:
        if "drivesim" in families:
            import drivesim  # noqa: F401
        if "highway-env" in families:
            import highway_env  # noqa: F401

            import scenarios.highway  # noqa: F401
    except ImportError:
        pass


def _died(task: tuple) -> RunResult:
    scenario, seed, driver = task[0], task[1], task[2]
    return RunResult(scenario=scenario.name, seed=int(seed), driver=driver_name(driver), status="error",
                     error="the worker process running this scenario died (killed by a signal, os._exit, or a "
                           "crash in native code); the other runs went on")


# -- baseline comparison --------------------------------------------------------------

def compare_run(run: RunResult, entry: dict | None, suite: Suite, scenario: Scenario) -> None:
    """Append to ``run.regressions`` every metric worse than ``entry`` beyond its tolerance,
    and a changed trajectory hash."""
    if run.status in ("error", "n/a"):
        return
    if entry is None:
        run.notes.append("not in the baseline")
        return
    base = entry.get("metrics", {})
    for metric, higher_is_better in METRICS.items():
        if metric not in base or base[metric] is None:
            continue
        b = float(base[metric])
        now = run.metrics.get(metric)
        if now is None:
            run.regressions.append(f"{metric}: baseline {_fmt(b)}, now not measured")
            continue
        tol = suite.tolerance(scenario, metric)
        allowed = max(tol.get("abs", 0.0), tol.get("rel", 0.0) * abs(b))
        worse = (b - now) if higher_is_better else (now - b)
        if worse > allowed + 1e-9:
            run.regressions.append(f"{metric}: {_fmt(now)} vs baseline {_fmt(b)} (tolerance {_fmt(allowed)})")
    old_hash = entry.get("trajectory_hash")
    if suite.check_hash and old_hash and old_hash != run.trajectory_hash:
        run.regressions.append(
            f"trajectory hash changed: {old_hash[:12]} -> {run.trajectory_hash[:12]} (the behaviour changed)")


# -- the suite ------------------------------------------------------------------------

def run_suite(
    suite: Suite,
    driver: Any = "reference",
    workers: int = 1,
    baseline: dict | None = None,
    progress: Callable[[RunResult, int, int], None] | None = None,
    env_overrides: dict | None = None,
    record: bool = False, mapper: Callable[[Callable, list[tuple]], Iterable[RunResult]] | None = None,
) -> SuiteResult:
    """Run every scenario of ``suite`` on its seeds; ``workers > 1`` runs them in that many processes (the driver
    spec must then be picklable), ``mapper(fn, arg_tuples)`` instead (results as they finish: ``regress --ray``).
    ``baseline`` is a loaded baseline (see :mod:`scenarios.baseline`) to compare with, or None. ``record`` keeps
    every run's per-step trajectory (``RunResult.trajectory``, for :mod:`scenarios.html_report`)."""
    check_driver(driver)
    t0 = time.perf_counter()
    tasks = [(sc, seed, driver, env_overrides, record) for sc in suite.scenarios for seed in sc.seeds]
    order = {(sc.name, seed): i for i, (sc, seed, *_) in enumerate(tasks)}
    results: list[RunResult] = []
    workers = max(1, min(int(workers), len(tasks)))
    if workers == 1 or mapper is not None:
        runs = mapper(_run_task, [(t,) for t in sorted(tasks, key=_cost, reverse=True)]) if mapper else map(_run_task, tasks)
        for r in runs:
            results.append(r)
            if progress:
                progress(r, len(results), len(tasks))
    else:
        method = _start_method()
        if method == "fork":
            _preload(suite)  # forked workers inherit the imports
        ctx = multiprocessing.get_context(method)

        def done(r: RunResult) -> None:
            results.append(r)
            if progress:
                progress(r, len(results), len(tasks))

        # the longest runs first, so that the workers finish together; a dead worker is one ERROR
        run_tasks(sorted(tasks, key=_cost, reverse=True), _run_task, workers, ctx, _worker_init, done, _died)
    results.sort(key=lambda r: order[(r.scenario, r.seed)])
    out = SuiteResult(suite=suite.name, driver=driver_name(driver), runs=results, workers=workers)
    if baseline is not None:
        by_name = {sc.name: sc for sc in suite.scenarios}
        runs = baseline.get("runs", {})
        for r in results:
            compare_run(r, runs.get(r.key), suite, by_name[r.scenario])
    out.wall_time = time.perf_counter() - t0
    return out
