"""The reference driver's clean laps on randomised test tracks: are the presets drivable?

    .venv/bin/python bench/randomized_reference.py --randomize full --tracks 100

One lap trial per test track (generator seeds 2,000,000 and up, ``Track-v0`` with
``randomize=``, episode seed 0: the same conditions for every driver); prints the summary and
each failure with what was drawn. Results: bench/RESULTS.md. ``bench/robust_driver.py`` uses
:func:`reference_trials` as its yardstick.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import drivesim  # noqa: E402
from drivesim.evaluation import TEST_SEED_START, heldout_tracks, parallel_lap_trials, randomized_settings, summary  # noqa: E402
from drivesim.tracks import GENERATORS  # noqa: E402


def parse_randomize(text: str) -> Any:
    """A preset name or a JSON table."""
    return json.loads(text) if text.lstrip().startswith("{") else text


def reference_trials(randomize: Any, count: int, workers: int = 1, env_kwargs: dict | None = None,
                     generator: str = "random", first: int = TEST_SEED_START) -> list:
    """The reference driver's lap trials on the ``count`` held-out tracks of ``generator`` from
    seed ``first`` (default: the test tracks) with ``randomize=`` (``"none"``: plain) on top of
    ``env_kwargs``, over ``workers`` processes."""
    world = randomized_settings(dict(env_kwargs or {}), randomize)
    return parallel_lap_trials(drivesim.ReferenceDriver, heldout_tracks(count, first, generator), workers, **world)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--randomize", default="full", help="a preset name or a JSON table")
    parser.add_argument("--tracks", type=int, default=100)
    parser.add_argument("--workers", type=int, default=1, help="processes (the results do not depend on it)")
    parser.add_argument("--generator", default="random", choices=GENERATORS, help="which generator's test tracks")
    parser.add_argument("--env-kwargs", default="{}", help="JSON: settings of the world (e.g. max_steps)")
    args = parser.parse_args()
    spec = parse_randomize(args.randomize)
    results = reference_trials(spec, args.tracks, args.workers, json.loads(args.env_kwargs), args.generator)
    for r in results:
        if not r.completed:
            print(f"not clean: {r.track} collisions={r.collisions} lap_progress={r.lap_progress:.2f} steps={r.steps} "
                  f"conditions={json.dumps(r.conditions)}")
    print(f"randomize={args.randomize}:", json.dumps(summary(results)))


if __name__ == "__main__":
    main()
