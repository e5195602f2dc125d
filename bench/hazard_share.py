"""How much of the reference driver's driving a box or a car shapes: the share of its labelled steps
that ``drivesim.driver.ExpertLabels`` marks ``info["expert_hazard"]``, the states that
``drivesim train --imitate-hazard-weight W`` weighs W times in DAgger's fit.

    python bench/hazard_share.py --world '{"randomize": {"base": "full", "traffic": [2, 5]}}' --episodes 15

The reference driver drives every step itself (DAgger's first round); episodes are seeded
``--first-seed`` and up, so a world's share is the same on every run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym

import drivesim  # noqa: F401  (registers the envs)
from drivesim.driver import EXPERT_KEY, HAZARD_KEY, ExpertLabels


def hazard_share(world: dict, episodes: int, first_seed: int) -> tuple[int, int]:
    """``(labelled steps, hazard steps)`` of the reference driver over ``episodes`` episodes."""
    env = ExpertLabels(gym.make("drivesim/RandomTrack-v0", **world))
    steps = hazard = 0
    try:
        for episode in range(episodes):
            _, info = env.reset(seed=first_seed + episode)
            done = False
            while not done:  # every observation but an episode's last is labelled
                steps += 1
                hazard += bool(info[HAZARD_KEY])
                _, _, terminated, truncated, info = env.step(info[EXPERT_KEY])
                done = terminated or truncated
    finally:
        env.close()
    return steps, hazard


def read_world(ap: argparse.ArgumentParser, given: str) -> dict:
    """``--world``'s settings: a JSON table, or a file holding one; a clear parser error otherwise."""
    if given.lstrip().startswith("{"):  # a table; not a path (a long one is no file name the OS takes)
        text = given
    elif Path(given).is_file():
        text = Path(given).read_text()
    else:
        ap.error(f"--world: {given!r} is neither a JSON table nor a file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        ap.error(f"--world: not a JSON table or a file holding one ({err})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="RandomTrack-v0 settings: a JSON table, or a file holding one")
    ap.add_argument("--episodes", type=int, default=15)
    ap.add_argument("--first-seed", type=int, default=10_000)
    args = ap.parse_args()
    world = read_world(ap, args.world)
    if args.episodes <= 0:
        ap.error("--episodes must be positive")
    steps, hazard = hazard_share(world, args.episodes, args.first_seed)
    print(f"{args.episodes} episodes (seeds {args.first_seed}-{args.first_seed + args.episodes - 1}): "
          f"{steps} labelled steps, {hazard} hazard ({100 * hazard / steps:.1f} %)")


if __name__ == "__main__":
    main()
