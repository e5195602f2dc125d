"""The reference driver's pass, step by step, on one builtin scenario: where the car is, what it
does, and what its traffic planner has decided, beside every car within 20 m behind to 95 m ahead
(gap along the road, offset across it, speed, and whether it is in sight of the car).

    python bench/trace_reference.py traffic-generated-mixed --reference '{"pass_line": "memoryless"}' --every 10

Prints a line every ``--every`` steps and at the end (a lap, a crash or the step limit).
"""

from __future__ import annotations

import argparse
import json

import drivesim
from scenarios.registry import get_scenario, make


def trace(scenario: str, reference: dict, seed: int, every: int, max_steps: int = 4000) -> list[str]:
    env = make(get_scenario(scenario))
    driver = drivesim.ReferenceDriver(env, **reference)
    obs, info = env.reset(seed=seed)
    driver.reset()
    sim, track = env.unwrapped, env.unwrapped.track
    lines = []
    for step in range(max_steps):
        action = driver(obs)
        obs, _, terminated, truncated, info = env.step(action)
        car = sim.car_state
        _, s, lateral = track.project(car["x"], car["y"])
        ended = terminated or truncated or info["laps"] >= 1
        if step % every == 0 or ended:
            planner, fleet = driver.traffic, sim.fleet
            seen = planner.in_sight(sim, car["x"], car["y"])
            cars = []
            for k in range(fleet.n):
                gap = float((fleet.s[k] - s + track.length / 2) % track.length - track.length / 2)
                if -20.0 < gap < 95.0:
                    cars.append(f"({gap:.1f} m, {float(fleet.offset[k]):+.2f} m, {float(fleet.speed[k]):.1f} m/s"
                                f"{'' if seen(k) else ', out of sight'})")
            lines.append(f"{step:5d} s={s:6.1f} across={lateral:+.2f} v={info['speed']:4.1f} steer={action[0]:+.2f} "
                         f"throttle={action[1]:+.2f} | passing={planner.passing} side={planner.side:+.0f} "
                         f"target={planner.target:+.2f} shift={planner.shift:+.2f} | " + " ".join(cars))
        if ended:
            lines.append(f"end at step {step}: laps {info['laps']}, collisions {info['collisions_by']}")
            break
    env.close()
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", help="a builtin scenario with traffic")
    ap.add_argument("--reference", default="{}", help="ReferenceDriver keywords, a JSON table")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    try:
        reference = json.loads(args.reference)
    except json.JSONDecodeError as err:
        ap.error(f"--reference: not a JSON table ({err})")
    try:
        get_scenario(args.scenario)
    except (KeyError, ValueError) as err:
        ap.error(f"no scenario {args.scenario!r} ({err})")
    if getattr(make(get_scenario(args.scenario)).unwrapped, "fleet", None) is None:
        ap.error(f"{args.scenario}: no traffic to trace")
    print("\n".join(trace(args.scenario, reference, args.seed, max(1, args.every))))


if __name__ == "__main__":
    main()
