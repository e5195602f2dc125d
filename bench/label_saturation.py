"""How often a driver's labels sit at a bound of the action space, and how often its actions do:
``--checkpoint`` drives ``--tracks`` plain held-out tracks (validation seeds, ``random:1000000`` and
up), and every step is labelled by the reference driver and, with ``--teachers``, by the mean
deterministic action of those checkpoints (the labels of a distillation).

    .venv/bin/python bench/label_saturation.py --checkpoint pretrained --tracks 6 \\
        --teachers runs/robust/teacher-seed0/imitation.pt,runs/robust/teacher-seed1/imitation.pt

The reference driver goes full throttle on about half of a plain lap. A student fitted by squared
error to labels at +1 is pulled in from the bound wherever neighbouring labels are lower, so it
rolls at 0.9 where its labels say 1.0, and a mean of such students never reaches the bound
(``--imitate-clip-aware`` fits the executed action instead; bench/RESULTS.md, "Weighting the
teachers, and fitting the clipped action").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import agents  # noqa: E402
import drivesim  # noqa: E402
from drivesim.driver import EXPERT_KEY, ExpertLabels  # noqa: E402
from drivesim.evaluation import heldout_tracks  # noqa: E402
from drivesim_cli.checkpoints import resolve_checkpoint, split_checkpoints  # noqa: E402


def shares(actions: np.ndarray) -> dict[str, float]:
    """The share of steps at each bound of drivesim's [-1, 1] steering and throttle (and near full throttle)."""
    return {"steer at a bound": float(np.mean(np.abs(actions[:, 0]) >= 1.0)),
            "throttle at +1": float(np.mean(actions[:, 1] >= 1.0)),
            "throttle >= 0.99": float(np.mean(actions[:, 1] >= 0.99)),
            "throttle at -1": float(np.mean(actions[:, 1] <= -1.0))}


def measure(checkpoint: str, teachers: str | None, tracks: int) -> dict[str, dict[str, float]]:
    policy = agents.load_policy(str(resolve_checkpoint(checkpoint)))
    settings = drivesim.observation_settings(policy.env_kwargs)
    ensemble = None
    if teachers:
        ensemble = agents.MeanPolicy.of([agents.load_policy(str(resolve_checkpoint(t)))
                                         for t in split_checkpoints(teachers, "--teachers")])
    rows: dict[str, list] = {"reference labels": [], "student actions": []}
    if ensemble is not None:
        rows["teacher-mean labels"] = []
    for track in tqdm(heldout_tracks(tracks), desc="tracks", leave=False):  # the validation set's first tracks
        env = ExpertLabels(gym.make("drivesim/Track-v0", track=track, max_steps=2000, **settings))
        obs, info = env.reset(seed=0)
        while True:
            action = policy(obs)
            rows["reference labels"].append(info[EXPERT_KEY])
            rows["student actions"].append(action)
            if ensemble is not None:
                rows["teacher-mean labels"].append(ensemble.batch(obs[None])[0])
            obs, _, terminated, truncated, info = env.step(action)
            if info.get("laps", 0) >= 1 or terminated or truncated:
                break
        env.close()
    return {name: {"steps": len(x), **shares(np.asarray(x, np.float32))} for name, x in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True, help="the driver that drives (a path or a shipped name)")
    parser.add_argument("--teachers", default=None, help="comma-separated checkpoints whose mean action labels too")
    parser.add_argument("--tracks", type=int, default=6)
    args = parser.parse_args()
    if args.tracks < 1:
        parser.error("--tracks must be at least 1")
    got = measure(args.checkpoint, args.teachers, args.tracks)
    columns = list(next(iter(got.values())))
    print("| | " + " | ".join(columns) + " |\n|---|" + "---|" * len(columns))
    for name, row in got.items():
        print(f"| {name} | {row['steps']} | " + " | ".join(f"{100 * row[c]:.1f} %" for c in columns[1:]) + " |")


if __name__ == "__main__":
    main()
