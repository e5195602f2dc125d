"""Results broken down by the conditions an episode was driven in, so that a failure reads as
"fails on ice" and not only as a lower percentage.

:func:`episode_conditions` reads, right after a reset, what the episode is driven in: the
drawn values of ``info["randomization"]`` (see :mod:`drivesim.randomize`) where the env
randomises, else the env's own settings, so that a plain ``friction=0.3`` run is "ice" too.
:func:`breakdown` groups driven episodes (:class:`drivesim.evaluation.LapTrial` or
:class:`drivesim.evaluation.Episode`) into the bands of :data:`BANDS`, and
:func:`breakdown_table` writes the same as Markdown::

    trials = lap_trials(make_driver, heldout_tracks(100, TEST_SEED_START), randomize="full")
    rows = breakdown(trials)          # [{"condition": "friction", "band": "ice/snow (<0.4)", "episodes": 14, ...}]
    print(breakdown_table(trials))

The bands follow the road conditions that :mod:`drivesim.randomize` documents for its
presets: tyre grip ~0.9-1.0 on dry asphalt, ~0.5-0.7 wet, ~0.3 packed snow (the builtin
``ice`` scenario is 0.3, ``low-grip`` 0.5); lidar range noise of a few cm in clear air,
decimetres in rain and spray (``noisy-sensors``: 0.5 m); generated tracks are 10-14 m wide and
``"full"`` narrows them to 6 m.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

__all__ = ["BANDS", "episode_conditions", "band_of", "breakdown", "breakdown_table"]

#: condition -> (what it is, [(upper bound, exclusive; band label), ...] in increasing order)
BANDS: dict[str, tuple[str, list[tuple[float, str]]]] = {
    "friction": ("tyre grip (x dry asphalt)",
                 [(0.4, "ice/snow (<0.4)"), (0.7, "wet (0.4-0.7)"), (math.inf, "dry (>=0.7)")]),
    "sensor_noise": ("ray noise (m, std)",
                     [(1e-9, "none"), (0.05, "clear air (<0.05 m)"), (0.2, "light rain (0.05-0.2 m)"),
                      (math.inf, "rain, spray (>=0.2 m)")]),
    "sensor_dropout": ("ray dropout (probability)",
                       [(1e-9, "none"), (0.02, "<2%"), (0.05, "2-5%"), (math.inf, ">=5%")]),
    "action_delay": ("actuator delay (policy steps)", [(0.5, "none"), (1.5, "1 step"), (math.inf, "2+ steps")]),
    "width": ("road width (m)", [(8.0, "narrow (<8 m)"), (10.0, "8-10 m"), (math.inf, "wide (>=10 m)")]),
    "obstacles": ("obstacles on the road", [(0.5, "none"), (2.5, "1-2"), (math.inf, "3+")]),
    "traffic": ("traffic cars", [(0.5, "none"), (3.5, "1-3"), (math.inf, "4+")]),
}


def episode_conditions(env: Any, info: Mapping[str, Any]) -> dict[str, float]:
    """What a drivesim env (possibly wrapped) drives its episode in, from the ``info`` of its
    reset: the values :data:`BANDS` names."""
    base = env.unwrapped
    cfg = base.config
    drawn = info.get("randomization") or {}

    def value(key: str, default: float) -> float:
        v = drawn.get(key)
        return float(default if v is None else v)

    fleet = getattr(base, "fleet", None)
    return {
        "friction": float(info["friction"]),
        "sensor_noise": value("sensor_noise", cfg.sensor_noise),
        "sensor_dropout": value("sensor_dropout", cfg.sensor_dropout),
        "action_delay": int(value("action_delay", cfg.action_delay)),
        "width": float(base.track.width),
        "obstacles": len(base.track.obstacles),
        "traffic": 0 if fleet is None else int(fleet.n),
    }


def band_of(condition: str, value: float) -> str:
    """The label of the band of :data:`BANDS` that ``value`` falls in."""
    for upper, label in BANDS[condition][1]:
        if value < upper:
            return label
    raise ValueError(f"{condition}={value!r}: in no band")  # only NaN gets here


def _outcome(result: Any) -> tuple[bool, float, int]:
    """(clean lap, first lap time or NaN, collisions) of a LapTrial or an Episode."""
    if hasattr(result, "completed"):  # a LapTrial
        return bool(result.completed), float(result.lap_time), int(result.collisions)
    clean = result.laps >= 1 and result.collisions == 0
    return clean, float(result.lap_times[0]) if result.lap_times else math.nan, int(result.collisions)


def breakdown(results: Sequence[Any], reference: Sequence[Any] | None = None) -> list[dict[str, Any]]:
    """One row per (condition, band) that has episodes: ``episodes``, ``clean_laps`` (a share),
    ``mean_lap_time`` (over clean laps; NaN without any), ``collisions`` (a sum). With
    ``reference`` (the same episodes driven by another driver, in the same order), also its
    clean laps and ``lap_time_ratio``: the mean of lap time / reference lap time over the
    episodes both lapped cleanly. Results without ``conditions`` are refused."""
    if reference is not None and len(reference) != len(results):
        raise ValueError(f"{len(results)} results but {len(reference)} reference results: the same episodes are needed")
    for r in results:
        if not getattr(r, "conditions", None):
            raise ValueError(f"{r.track} seed {r.seed}: no conditions recorded")
    rows = []
    for condition, (_, bands) in BANDS.items():
        groups: dict[str, list[int]] = {label: [] for _, label in bands}
        for i, r in enumerate(results):
            groups[band_of(condition, r.conditions[condition])].append(i)
        for label, members in groups.items():
            if members:
                rows.append(_row(condition, label, [results[i] for i in members],
                                 None if reference is None else [reference[i] for i in members]))
    return rows


def _row(condition: str, band: str, results: list, reference: list | None) -> dict[str, Any]:
    outcomes = [_outcome(r) for r in results]
    times = [t for clean, t, _ in outcomes if clean]
    row = {"condition": condition, "band": band, "episodes": len(results),
           "clean_laps": sum(c for c, _, _ in outcomes) / len(results),
           "mean_lap_time": sum(times) / len(times) if times else math.nan,
           "collisions": sum(n for _, _, n in outcomes)}
    if reference is not None:
        ref = [_outcome(r) for r in reference]
        ratios = [a[1] / b[1] for a, b in zip(outcomes, ref) if a[0] and b[0]]
        row["reference_clean_laps"] = sum(c for c, _, _ in ref) / len(ref)
        row["lap_time_ratio"] = sum(ratios) / len(ratios) if ratios else math.nan
    return row


def breakdown_table(results: Sequence[Any], reference: Sequence[Any] | None = None,
                    rows: Iterable[dict[str, Any]] | None = None) -> str:
    """:func:`breakdown` as a Markdown table (``rows``: already computed ones)."""
    rows = list(breakdown(results, reference) if rows is None else rows)
    with_ref = reference is not None
    fmt = lambda v, spec: "-" if isinstance(v, float) and math.isnan(v) else format(v, spec)  # noqa: E731
    head = "| condition | band | episodes | clean laps | mean lap time (s) | collisions |"
    lines = [head + (" reference clean laps | lap time / reference |" if with_ref else ""),
             "|---|---|---|---|---|---|" + ("---|---|" if with_ref else "")]
    previous = None
    for row in rows:
        name = BANDS[row["condition"]][0] if row["condition"] != previous else ""
        previous = row["condition"]
        line = (f"| {name} | {row['band']} | {row['episodes']} | {row['clean_laps']:.0%} | "
                f"{fmt(row['mean_lap_time'], '.2f')} | {row['collisions']} |")
        if with_ref:
            line += f" {row['reference_clean_laps']:.0%} | {fmt(row['lap_time_ratio'], '.3f')} |"
        lines.append(line)
    return "\n".join(lines) + "\n"
