"""Lap trials: does a driver complete a clean lap, and how fast?

A *lap trial* drives one episode on one track until the first lap is complete, the car
touches a wall (the episode terminates), or the step limit truncates it. It succeeds when a
lap is completed with no contact. Held-out evaluation runs lap trials on generated tracks
whose generator seeds lie outside ``RandomTrack-v0``'s training range (``>= 1_000_000`` by
default), so the driver has never seen them::

    from drivesim.evaluation import heldout_tracks, lap_trials
    results = lap_trials(lambda env: drivesim.ReferenceDriver(env), heldout_tracks(20))
    summary(results)   # {"completion": 1.0, "mean_lap_time": 41.2, ...}

:func:`parallel_lap_trials` runs them in worker processes. :func:`evaluation_table` tables an
agent's lap trials against the reference driver's (Markdown and a JSON-ready dict), for
``drivesim quickstart`` and ``bench/``.

A driver factory is a callable ``env -> policy`` and a policy a callable ``obs -> action``,
so a trained network (``lambda env: agents.load_policy(path)``) and the reference driver are
evaluated alike.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterable, Sequence

import gymnasium as gym
import numpy as np

from .conditions import breakdown, breakdown_table, episode_conditions
from .registration import fixed_track_env, is_drivesim_env
from .tracks import GENERATORS

Policy = Callable[[np.ndarray], Any]
DriverFactory = Callable[[gym.Env], Policy]

#: first generator seed of the held-out tracks: RandomTrack-v0 trains on seeds below it
HELDOUT_SEED_START = 1_000_000
#: first generator seed of the test tracks: held out too, and apart from the held-out tracks
#: that training uses to pick its best checkpoint, so that a final evaluation is unbiased
TEST_SEED_START = 2_000_000


def randomized_settings(env_kwargs: dict[str, Any], randomize: Any) -> dict[str, Any]:
    """``env_kwargs`` with ``randomize=`` (a preset name or a table, checked: a bad one is an
    :class:`~drivesim.config.EnvConfigError`) in place of theirs; ``"none"`` removes it (the
    plain world). For evaluating one set of held-out tracks plain and randomised."""
    from .randomize import Randomization

    spec = Randomization.parse(randomize)
    settings = {k: v for k, v in env_kwargs.items() if k != "randomize"}
    if spec.active:
        settings["randomize"] = randomize
    return settings


def heldout_tracks(count: int, start: int = HELDOUT_SEED_START, generator: str = "random") -> list[str]:
    """``count`` generated tracks that ``RandomTrack-v0`` (default seed range) never trains on,
    from ``generator`` (``"random"``: star-shaped; ``"switchback"``: hairpins in a row; ``"fast"``: long sweeping bends)."""
    if count < 1:
        raise ValueError(f"count={count!r}: need at least one held-out track")
    if generator not in GENERATORS:
        raise ValueError(f"generator={generator!r}: unknown (known: {', '.join(GENERATORS)})")
    return [f"{generator}:{start + i}" for i in range(count)]


@dataclass
class LapTrial:
    """What one lap trial measured. ``lap_time`` is ``nan`` when no lap was completed;
    ``conditions`` what it was driven in (:func:`drivesim.conditions.episode_conditions`)."""

    track: str
    seed: int
    completed: bool
    lap_time: float
    collisions: int
    lap_progress: float
    episode_return: float
    steps: int
    conditions: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lap_time"] = None if math.isnan(self.lap_time) else self.lap_time
        return d


@dataclass
class Episode:
    """One driven episode as ``drivesim eval`` reports it, with the ``conditions`` it was
    driven in (:func:`drivesim.conditions.episode_conditions`)."""

    track: str
    seed: int
    episode_return: float
    steps: int
    laps: int
    lap_times: list[float]
    collisions: int
    terminated: bool
    truncated: bool
    conditions: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lap_time"] = self.lap_times[0] if self.lap_times else None
        return d


def drive(env: gym.Env, policy: Policy, seed: int = 0, until_first_lap: bool = False) -> tuple[Episode, dict[str, Any]]:
    """Drive ``env`` (a drivesim env, possibly wrapped) with ``policy`` until the episode ends
    (or, with ``until_first_lap``, the first lap is complete). Returns the episode and the last info."""
    obs, info = env.reset(seed=seed)
    conditions = episode_conditions(env, info)
    if hasattr(policy, "reset"):
        policy.reset()
    total, steps = 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        if until_first_lap and info["laps"] >= 1:
            break
    episode = Episode(track=str(info["track"]), seed=seed, episode_return=total, steps=steps, laps=int(info["laps"]),
                      lap_times=[float(t) for t in info["lap_times"]], collisions=int(info["collisions"]),
                      terminated=bool(terminated), truncated=bool(truncated), conditions=conditions)
    return episode, info


def lap_trial(env: gym.Env, policy: Policy, seed: int = 0) -> LapTrial:
    """Drive ``env`` with ``policy`` until the first lap is complete or the episode ends."""
    ep, info = drive(env, policy, seed, until_first_lap=True)
    lap_done = ep.laps >= 1
    return LapTrial(
        track=ep.track,
        seed=seed,
        completed=bool(lap_done and ep.collisions == 0),
        lap_time=ep.lap_times[0] if lap_done else math.nan,
        collisions=ep.collisions,
        lap_progress=1.0 if lap_done else float(info["lap_progress"]),
        episode_return=ep.episode_return,
        steps=ep.steps,
        conditions=ep.conditions,
    )


def lap_trials(make_driver: DriverFactory, tracks: Iterable[str], seed: int = 0,
               env_id: str = "drivesim/Track-v0", **env_kwargs: Any) -> list[LapTrial]:
    """One lap trial per track (episode seed ``seed``) on ``env_id``'s one-track twin
    (:func:`drivesim.fixed_track_env`: a random-track env id and its settings, e.g. a training
    run's, work too); ``env_kwargs`` go to ``gymnasium.make`` (``max_steps`` defaults to the
    env's, which leaves time for a lap of any generated track; ``render_mode`` is dropped: a
    lap trial is never rendered)."""
    if not is_drivesim_env(env_id):
        raise ValueError(f"{env_id!r} is not a drivesim env: lap trials need drivesim's tracks, laps and collisions")
    settings = {k: v for k, v in env_kwargs.items() if k != "render_mode"}
    results = []
    for track in tracks:
        gym_id, kwargs = fixed_track_env(env_id, settings, track)
        env = gym.make(gym_id, **kwargs)
        try:
            results.append(lap_trial(env, make_driver(env), seed=seed))
        finally:
            env.close()
    return results


def parallel_lap_trials(make_driver: DriverFactory, tracks: Iterable[str], workers: int = 2, seed: int = 0,
                        env_id: str = "drivesim/Track-v0", **env_kwargs: Any) -> list[LapTrial]:
    """:func:`lap_trials` spread over ``workers`` spawned processes, in the same order and with
    the same results (a trial depends only on its track, seed and settings). ``make_driver``
    must pickle: a class (``drivesim.ReferenceDriver``) or an object of a module-level class."""
    tracks = list(tracks)
    if workers < 1:
        raise ValueError(f"workers={workers!r}: need at least one")
    if workers == 1 or len(tracks) < 2:
        return lap_trials(make_driver, tracks, seed, env_id, **env_kwargs)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    size = max(1, math.ceil(len(tracks) / (4 * workers)))  # a few chunks a worker: uneven laps balance out
    chunks = [tracks[i:i + size] for i in range(0, len(tracks), size)]
    with ProcessPoolExecutor(min(workers, len(chunks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        parts = pool.map(_lap_trials_chunk, [(make_driver, chunk, seed, env_id, env_kwargs) for chunk in chunks])
        return [trial for part in parts for trial in part]


def _lap_trials_chunk(job: tuple) -> list[LapTrial]:
    make_driver, tracks, seed, env_id, env_kwargs = job
    return lap_trials(make_driver, tracks, seed, env_id, **env_kwargs)


def summary(results: Sequence[LapTrial]) -> dict[str, float]:
    """Completion rate, mean lap time over completed laps, mean return and collisions."""
    if not results:
        raise ValueError("no lap trials to summarise")
    times = [r.lap_time for r in results if r.completed]
    return {
        "trials": len(results),
        "completion": sum(r.completed for r in results) / len(results),
        "mean_lap_time": float(np.mean(times)) if times else math.nan,
        "mean_return": float(np.mean([r.episode_return for r in results])),
        "mean_lap_progress": float(np.mean([r.lap_progress for r in results])),
        "collisions": int(sum(r.collisions for r in results)),
    }


def relative_lap_times(results: Sequence[LapTrial], reference: Sequence[LapTrial]) -> list[float]:
    """Lap time / the reference's lap time on the same track, for tracks both completed."""
    ref = {(r.track, r.seed): r.lap_time for r in reference if r.completed}
    return [r.lap_time / ref[(r.track, r.seed)] for r in results if r.completed and (r.track, r.seed) in ref]


def evaluation_table(agent_trials, reference_trials, agent_name: str = "trained agent") -> tuple[str, dict[str, Any]]:
    """A Markdown table of the agent against the reference driver on the same tracks, broken
    down by condition (:func:`drivesim.conditions.breakdown`), and the same as a JSON-ready dict."""
    a, r = summary(agent_trials), summary(reference_trials)
    rows = breakdown(agent_trials, reference_trials)
    rel = relative_lap_times(agent_trials, reference_trials)
    fmt = lambda v, spec: "-" if isinstance(v, float) and math.isnan(v) else format(v, spec)  # noqa: E731
    lines = [
        "| driver | tracks | clean laps | mean lap time (s) | mean return | collisions |",
        "|---|---|---|---|---|---|",
        f"| {agent_name} | {a['trials']} | {a['completion']:.0%} | {fmt(a['mean_lap_time'], '.2f')} | {a['mean_return']:.1f} | {a['collisions']} |",
        f"| reference driver | {r['trials']} | {r['completion']:.0%} | {fmt(r['mean_lap_time'], '.2f')} | {r['mean_return']:.1f} | {r['collisions']} |",
        "",
        "Lap time relative to the reference driver, on tracks both lapped: "
        + (f"mean {sum(rel) / len(rel):.3f}, worst {max(rel):.3f} ({len(rel)} tracks)" if rel else "no track lapped by both"),
        "",
        "By condition (`drivesim.conditions`: the bands of what each track was driven in, as drawn at its reset):",
        "",
        breakdown_table(agent_trials, reference_trials, rows=rows),
        "| track | agent | agent lap (s) | reference lap (s) |",
        "|---|---|---|---|",
    ]
    for ta, tr in zip(agent_trials, reference_trials):
        verdict = "clean lap" if ta.completed else (f"collision at {ta.lap_progress:.0%}" if ta.collisions else f"{ta.lap_progress:.0%} of a lap")
        lines.append(f"| {ta.track} | {verdict} | {fmt(ta.lap_time, '.2f')} | {fmt(tr.lap_time, '.2f')} |")
    data = {"agent": a, "reference": r, "relative_lap_times": rel, "breakdown": rows,
            "tracks": [{"agent": ta.to_dict(), "reference": tr.to_dict()} for ta, tr in zip(agent_trials, reference_trials)]}
    return "\n".join(lines) + "\n", nan_to_none(data)


def nan_to_none(value: Any) -> Any:
    """JSON has no NaN: an absent lap time is null."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: nan_to_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [nan_to_none(v) for v in value]
    return value
