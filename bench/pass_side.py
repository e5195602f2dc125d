"""Which side the reference driver passes a car on, from starts a few cm apart: the side of its
labels that a DAgger student must tell from its observation (``ReferenceDriver(pass_side=...)``,
``drivesim train --imitate-pass-side``).

    python bench/pass_side.py --offsets 21

For each scenario (a car in the middle of the oval's road: stopped, or slow and keeping its line),
with its car moved to ``--car-s`` m ahead of the start, so that the reference driver chooses its
side at the start, each rule and each start offset across the road (``--spread`` m either side of
the centreline), the reference drives one lap; the row is the side it was on (L/R of the car) when
alongside it, ``x`` for a lap not completed cleanly. The start offset stands for where a DAgger
student has driven the car when the reference labels its state: a rule whose letters change from
one start to the next gives the student labels it cannot tell apart, and fitted to both sides it
drives between them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import drivesim
from drivesim.driver import PASS_SIDES
from scenarios.registry import get_scenario, make

SCENARIOS = ("traffic-stopped-bend", "traffic-overtake-oval")


def side_passed(scenario: str, pass_side: str, start_offset: float, car_s: float) -> str:
    """``"L"`` or ``"R"``: the side of the scenario's first car (moved to ``car_s``) the reference
    driver was on when alongside it, starting ``start_offset`` m left of the oval's start; ``"x"``:
    no clean lap."""
    traffic = [{**car, "s": car_s} for car in get_scenario(scenario).env_kwargs["traffic"]]
    env = make(scenario, start=[0.0, float(start_offset), 0.0], start_noise=0.0, traffic=traffic)
    try:
        driver = drivesim.ReferenceDriver(env, pass_side=pass_side)
        env.reset(seed=0)
        driver.reset()
        sim = env.unwrapped
        track = sim.track
        beside = []
        while True:
            _, _, terminated, truncated, info = env.step(driver())
            state = sim.car_state
            _, s, lateral = track.project(state["x"], state["y"])
            _, car_s, car_lateral = track.project(float(sim.fleet.x[0]), float(sim.fleet.y[0]))
            ds = (car_s - s + track.length / 2) % track.length - track.length / 2
            if abs(ds) < 2.0:
                beside.append(lateral - car_lateral)
            if info["laps"] >= 1 or terminated or truncated:
                break
    finally:
        env.close()
    if info["laps"] < 1 or info["collisions"] or not beside:
        return "x"
    return "L" if np.mean(beside) > 0 else "R"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offsets", type=int, default=21, help="start offsets, evenly across [-spread, spread]")
    ap.add_argument("--spread", type=float, default=1.0, help="m either side of the centreline")
    ap.add_argument("--car-s", type=float, default=60.0, help="the car's place, m along the road from the start")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()
    if args.offsets < 2 or not args.spread > 0:
        ap.error("--offsets must be at least 2 and --spread a positive number of metres")
    starts = np.linspace(-args.spread, args.spread, args.offsets)
    print(f"the car {args.car_s:g} m ahead; start offsets {starts[0]:+.2f} .. {starts[-1]:+.2f} m, {args.offsets} of "
          "them (left to right below: right of the centreline first); L/R: the side of the car passed, x: no clean lap")
    rows = {}
    for scenario in SCENARIOS:
        for rule in PASS_SIDES:
            sides = "".join(side_passed(scenario, rule, float(y), args.car_s) for y in starts)
            rows[f"{scenario} {rule}"] = sides
            flips = sum(a != b for a, b in zip(sides, sides[1:]))
            print(f"{scenario:22s} pass_side={rule:5s} {sides}  left {sides.count('L')}/{len(sides)}, "
                  f"{flips} changes between neighbouring starts", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"starts": starts.round(4).tolist(), "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
