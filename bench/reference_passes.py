"""How often a training world shows a driver how to pass a car, and how fast it drives: the
reference driver drives ``--episodes`` episodes of ``drivesim/RandomTrack-v0`` in each world given,
and the object list (``observe_objects``) counts the steps it spends passing a moving car at speed
(the car within 6 m behind to 20 m ahead, closing at more than 6 m/s) and following one (0-30 m
ahead, within 2 m/s of its speed); the steps above 28, 32 and 36 m/s are counted too.

    .venv/bin/python bench/reference_passes.py --episodes 40 \
        '{"randomize": {"base": "full"}, "observe_objects": 4, "object_range": 90.0}' \
        '{"randomize": {"base": "full", "width_scale": [0.6, 1.4]}, "observe_objects": 4, "object_range": 90.0}'

A world is the ``--env-kwargs`` JSON of a training run (or a file holding it); it must list objects
(``observe_objects`` >= 1). Episode seeds are 7000 and up, the same for every world. A DAgger
student learns a manoeuvre from the states where its teacher makes it, so a world where the
reference driver mostly follows cannot teach passing, whatever the budget; nor can a world where
it never drives at 32 m/s teach the straights of ``flow``, where it runs at 39.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import drivesim  # noqa: E402,F401  (registers the envs)
from drivesim.driver import EXPERT_KEY, ExpertLabels  # noqa: E402
from drivesim.env import observation_layout  # noqa: E402
from drivesim.objects import KIND_CAR, OBJECT_DIMS  # noqa: E402

SPEED_SCALE = 50.0  # the object list's speeds and the observation's own speed are / 50 m/s
FAST_SPEEDS = (28, 32, 36)  # m/s: the reference's top speed is 40, and it runs flow's straights at 38-39


def world(text: str) -> dict:
    path = Path(text)
    raw = path.read_text() if not text.lstrip().startswith("{") and path.exists() else text
    try:
        kwargs = json.loads(raw)
    except json.JSONDecodeError as err:
        raise SystemExit(f"reference_passes: {text[:60]!r} is neither a JSON table nor a file holding one ({err})")
    if int(kwargs.get("observe_objects", 0)) < 1:
        raise SystemExit("reference_passes: the world must list objects (observe_objects >= 1)")
    return kwargs


def count(kwargs: dict, episodes: int) -> dict:
    env = ExpertLabels(gym.make("drivesim/RandomTrack-v0", **kwargs))
    cfg = env.unwrapped.config
    slots, reach = cfg.observe_objects, env.unwrapped.objects.range
    objects = observation_layout(cfg)["objects"]
    steps = passing = passes = following = 0
    fast = dict.fromkeys(FAST_SPEEDS, 0)
    for episode in tqdm(range(episodes), desc="episodes", leave=False):
        obs, info = env.reset(seed=7000 + episode)
        was_passing = False
        for _ in range(cfg.max_steps):
            listed = obs[objects].reshape(slots, OBJECT_DIMS)
            own_speed = obs[cfg.num_rays] * SPEED_SCALE  # the speed reading the driver sees
            cars = listed[(listed[:, 0] == KIND_CAR) & (listed[:, 4] > 0.02)]
            gap, closing = cars[:, 1] * reach, own_speed - cars[:, 4] * SPEED_SCALE
            now = bool(np.any((gap > -6) & (gap < 20) & (closing > 6)))
            following += int(np.sum((gap > 0) & (gap < 30) & (np.abs(closing) < 2)))
            passing += now
            passes += now and not was_passing
            was_passing = now
            obs, _, terminated, truncated, info = env.step(info[EXPERT_KEY])
            steps += 1
            for speed in FAST_SPEEDS:
                fast[speed] += info["speed"] > speed
            if terminated or truncated:
                break
    return {"steps": steps, "passing_steps": passing, "passes": passes, "following_steps": following,
            "fast_steps": fast}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("worlds", nargs="+", help="--env-kwargs JSON tables (or files holding one)")
    parser.add_argument("--episodes", type=int, default=40)
    args = parser.parse_args()
    for text in args.worlds:
        got = count(world(text), args.episodes)
        print(f"{text[:90]}\n  {got['steps']} steps: {got['passes']} passes ({got['passing_steps']} steps passing a car "
              f"at more than 6 m/s), {got['following_steps']} steps following one; above "
              + " / ".join(f"{v}" for v in FAST_SPEEDS) + " m/s: "
              + " / ".join(f"{100 * n / max(1, got['steps']):.2f} %" for n in got["fast_steps"].values()) + " of the steps")


if __name__ == "__main__":
    main()
