"""How closely a checkpoint drives like its labels, in the states where a box or a car shapes them
and in the rest: the student drives (DAgger's view of it), the reference driver labels every state
it reaches (``drivesim.driver.ExpertLabels``), and the mean squared error of steering and throttle
is split by ``info["expert_hazard"]``.

    python bench/hazard_fit.py --checkpoint runs/t/imitation.pt --world bench/results/robust_s18/haz_world.json \\
        --reference '{"pass_side": "left", "box_line": "margin"}' --episodes 10

Episodes are seeded ``--first-seed`` and up, so a checkpoint's numbers are the same on every run.
The student's own steering against the label's, in the hazard states, is also printed as a slope
(least squares through the origin): 1 where it steers as much as the labels, 0.25 where a quarter.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import drivesim  # noqa: F401  (registers the envs)
from agents import load_policy
from drivesim.driver import EXPERT_KEY, HAZARD_KEY, ExpertLabels
from drivesim_cli import CLIError
from drivesim_cli.checkpoints import resolve_checkpoint
from hazard_share import read_world


def hazard_fit(checkpoint: str, world: dict, reference: dict, episodes: int, first_seed: int) -> dict:
    """Per kind of state (``"hazard"``, ``"plain"``): steps, the steering and throttle MSE against
    the labels, and the student's steering slope on the labels'."""
    policy = load_policy(resolve_checkpoint(checkpoint))
    env = ExpertLabels(gym.make("drivesim/RandomTrack-v0", **world), **reference)
    rows = {"hazard": [], "plain": []}
    crashed = 0
    try:
        for episode in range(episodes):
            obs, info = env.reset(seed=first_seed + episode)
            done = False
            while not done:
                action = np.asarray(policy(obs), dtype=np.float64)
                rows["hazard" if info[HAZARD_KEY] else "plain"].append((*action, *info[EXPERT_KEY]))
                obs, _, terminated, truncated, info = env.step(action.astype(np.float32))
                done = terminated or truncated
            crashed += bool(terminated)
    finally:
        env.close()
    out = {"episodes": episodes, "crashed": crashed}
    for kind, r in rows.items():
        a = np.array(r).reshape(-1, 4)
        steer, throttle, label_steer, label_throttle = a.T
        out[kind] = {"steps": len(a),
                     "steer_mse": float(np.mean((steer - label_steer) ** 2)) if len(a) else None,
                     "throttle_mse": float(np.mean((throttle - label_throttle) ** 2)) if len(a) else None,
                     "steer_slope": float(steer @ label_steer / max(label_steer @ label_steer, 1e-12)) if len(a) else None}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a checkpoint file, a run directory or a shipped name")
    ap.add_argument("--world", required=True, help="RandomTrack-v0 settings: a JSON table, or a file holding one")
    ap.add_argument("--reference", default="{}", help="ReferenceDriver keywords of the labels, a JSON table")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=10_000)
    args = ap.parse_args()
    world = read_world(ap, args.world)
    try:
        reference = json.loads(args.reference)
    except json.JSONDecodeError as err:
        ap.error(f"--reference: not a JSON table ({err})")
    if args.episodes <= 0:
        ap.error("--episodes must be positive")
    try:
        resolve_checkpoint(args.checkpoint)
    except CLIError as err:
        ap.error(str(err))
    result = hazard_fit(args.checkpoint, world, reference, args.episodes, args.first_seed)
    print(f"{args.checkpoint}: {args.episodes} episodes (seeds {args.first_seed}+), {result['crashed']} ended in a crash")
    print("| states | steps | steering MSE | throttle MSE | steering slope on the labels' |\n|---|---|---|---|---|")
    for kind in ("hazard", "plain"):
        r = result[kind]
        if r["steps"]:
            print(f"| {kind} | {r['steps']} | {r['steer_mse']:.4f} | {r['throttle_mse']:.4f} | {r['steer_slope']:.2f} |")
        else:
            print(f"| {kind} | 0 | - | - | - |")


if __name__ == "__main__":
    main()
