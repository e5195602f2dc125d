"""Can a student tell its labels apart? The reference driver's DAgger labels, fitted offline by a
network of the students' size, and the held-out error split by kind of state; then the same fit
given one of the reference's own planning variables as an extra input. Where that input halves the
error, the labels depend on something the observation does not show: a student fitted to them
averages what it cannot tell apart, and steers part of the way.

    python bench/label_fit.py --world bench/results/robust_s18/haz_world.json \\
        --reference '{"pass_side": "left", "box_line": "margin", "pass_line": "memoryless"}' --episodes 140

States come as DAgger's later rounds make them: ``--driver`` (a checkpoint) drives, the reference
drives instead with probability ``--expert-share`` at each step, and the reference labels every
state (``drivesim.driver.ExpertLabels``). Episodes are seeded ``--first-seed`` and up; a fifth of
them (every fifth seed) are held out; the fit is seeded; so a configuration's numbers are the same
on every run. The kinds of states: *passing* (the reference is passing a car), *box* (a box or a
car following shaped the label, and a box is in the object list), *other hazard* (the rest of the
states ``ReferenceDriver.hazard`` marks) and *plain*. The planning variables (``--privileged``):
``shift`` (metres beside the planned path it steers for), ``target`` (where that shift is going),
``side`` (+1 passing on the left, -1 on the right, 0 not passing).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import drivesim  # noqa: F401  (registers the envs)
from agents import load_policy
from agents.policies import mlp
from drivesim.driver import EXPERT_KEY, HAZARD_KEY, ExpertLabels
from drivesim.env import observation_layout
from drivesim.objects import KIND_BOX, KIND_CAR, OBJECT_DIMS
from drivesim_cli import CLIError
from drivesim_cli.checkpoints import resolve_checkpoint
from hazard_share import read_world

PRIVILEGED = ("none", "shift", "target", "side")
KINDS = ("passing", "box", "other hazard", "plain")


def collect(driver: str, world: dict, reference: dict, episodes: int, first_seed: int, expert_share: float) -> dict:
    """The labelled states of ``episodes`` episodes: observations, labels, episode seeds, kinds, the
    reference's planning variables at each, and whether the object list shows a car."""
    policy = load_policy(resolve_checkpoint(driver))
    env = ExpertLabels(gym.make("drivesim/RandomTrack-v0", **world), **reference)
    cfg = env.unwrapped.config
    objects = observation_layout(cfg).get("objects")  # where the object list sits
    rng = np.random.default_rng(first_seed)
    rows: dict[str, list] = {k: [] for k in ("obs", "label", "seed", "kind", "shift", "target", "side",
                                                 "car_listed")}
    try:
        for seed in range(first_seed, first_seed + episodes):
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                planner = env.driver.traffic
                passing = planner.passing >= 0
                listed = obs[objects].reshape(-1, OBJECT_DIMS)[:, 0] if objects else np.zeros(0)
                box_listed = bool(np.any(np.abs(listed - KIND_BOX) < 1e-3))
                car_listed = bool(np.any(np.abs(listed - KIND_CAR) < 1e-3))
                kind = ("passing" if passing else "box" if box_listed else "other hazard") if info[HAZARD_KEY] else "plain"
                label = np.asarray(info[EXPERT_KEY], np.float32)
                for key, value in (("obs", obs), ("label", label), ("seed", seed), ("kind", kind),
                                   ("shift", planner.shift), ("target", planner.target),
                                   ("side", planner.side if passing else 0.0), ("car_listed", car_listed)):
                    rows[key].append(value)
                action = label if rng.random() < expert_share else np.asarray(policy(obs), np.float32)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
    finally:
        env.close()
    return {k: np.asarray(v) for k, v in rows.items()}


def fit(data: dict, privileged: str, hidden: tuple[int, ...], epochs: int, seed: int = 0) -> dict:
    """Fit an MLP (tanh, orthogonal init, Adam 1e-3, batches of 1024, squared error, as DAgger's fit)
    to the labels of the training episodes, with ``privileged`` as an extra input; the held-out
    episodes' steering MSE and slope (least squares through the origin) per kind of state."""
    torch.manual_seed(seed)
    x = data["obs"].astype(np.float32)
    if privileged != "none":
        x = np.concatenate([x, data[privileged][:, None].astype(np.float32)], 1)
    held_out = data["seed"] % 5 == 0
    train = ~held_out
    if not train.any() or not held_out.any():
        raise ValueError("label_fit: too few episodes to hold a fifth out (give at least 5)")
    mean, std = x[train].mean(0), x[train].std(0) + 1e-8
    inputs = torch.from_numpy(np.clip((x - mean) / std, -10, 10).astype(np.float32))
    labels = torch.from_numpy(data["label"].astype(np.float32))
    net = mlp(inputs.shape[1], hidden, labels.shape[1], "tanh", ortho_init=True, out_gain=0.01)  # as the actor
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    rows = torch.from_numpy(np.flatnonzero(train))
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = rows[torch.randperm(len(rows), generator=generator)]
        for start in range(0, len(order), 1024):
            idx = order[start:start + 1024]
            loss = ((net(inputs[idx]) - labels[idx]) ** 2).sum(-1).mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        steer = net(inputs).numpy()[:, 0]
    label_steer = data["label"][:, 0]
    out = {}
    for kind in KINDS + ("hazard",):
        m = held_out & ((data["kind"] != "plain") if kind == "hazard" else (data["kind"] == kind))
        s, t = steer[m], label_steer[m]
        out[kind] = {"states": int(m.sum()),
                     "steer_mse": float(np.mean((s - t) ** 2)) if m.any() else None,
                     "steer_slope": float(s @ t / max(t @ t, 1e-12)) if m.any() else None}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="RandomTrack-v0 settings: a JSON table, or a file holding one")
    ap.add_argument("--reference", default="{}", help="ReferenceDriver keywords of the labels, a JSON table")
    ap.add_argument("--driver", default="pretrained", help="the checkpoint that drives the states")
    ap.add_argument("--expert-share", type=float, default=0.3, help="the reference drives this share of the steps")
    ap.add_argument("--episodes", type=int, default=140)
    ap.add_argument("--first-seed", type=int, default=20_000)
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--hidden", default="256,256", help="the fitted network's hidden sizes")
    ap.add_argument("--privileged", default=",".join(PRIVILEGED), metavar="NAME,...",
                    help=f"one fit per name, with that planning variable as an extra input: {', '.join(PRIVILEGED)}")
    ap.add_argument("--data", type=Path, default=None,
                    help="an .npz of the labelled states: read if it is there (the world and driver options are then "
                         "its own), else collected and written there, so that several fits share one collection")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the fits (their floats depend on it)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(max(1, args.threads))
    world = read_world(ap, args.world)
    try:
        reference = json.loads(args.reference)
    except json.JSONDecodeError as err:
        ap.error(f"--reference: not a JSON table ({err})")
    names = [n for n in args.privileged.split(",") if n]
    unknown = [n for n in names if n not in PRIVILEGED]
    if unknown or not names:
        ap.error(f"--privileged: {', '.join(map(repr, unknown)) or 'nothing given'}; choose from {', '.join(PRIVILEGED)}")
    if args.episodes < 5 or args.epochs <= 0 or not 0.0 <= args.expert_share <= 1.0:
        ap.error("--episodes must be >= 5 (a fifth is held out), --epochs > 0, --expert-share in [0, 1]")
    try:
        hidden = tuple(int(h) for h in args.hidden.split(","))
    except ValueError:
        ap.error(f"--hidden: whole numbers separated by commas, got {args.hidden!r}")
    try:
        resolve_checkpoint(args.driver)
    except CLIError as err:
        ap.error(str(err))
    if args.data is not None and args.data.is_file():
        with np.load(args.data) as saved:
            data = {k: saved[k] for k in saved.files}
        print(f"labelled states read from {args.data}")
    else:
        data = collect(args.driver, world, reference, args.episodes, args.first_seed, args.expert_share)
        if args.data is not None:
            np.savez_compressed(args.data, **data)
    held = data["seed"] % 5 == 0
    counts = {k: int(np.sum(held & (data["kind"] == k))) for k in KINDS}
    print(f"{len(data['seed'])} labelled states of {len(np.unique(data['seed']))} episodes; held out: "
          + ", ".join(f"{k} {n}" for k, n in counts.items()), flush=True)
    passing = data["kind"] == "passing"
    seen = float(np.mean(data["car_listed"][passing])) if passing.any() else None
    if seen is not None:
        print(f"passing states whose object list shows a car: {seen:.1%} (the rest: the car it passes is out of sight)")
    results = {name: fit(data, name, hidden, args.epochs) for name in names}
    print("\n| extra input | hazard states: steering MSE, slope | passing | box | other hazard | plain |\n"
          "|---|---|---|---|---|---|")
    for name, r in results.items():
        cells = [f"{r[k]['steer_mse']:.4f}, {r[k]['steer_slope']:.2f}" if r[k]["states"] else "-"
                 for k in ("hazard",) + KINDS]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if args.json:
        args.json.write_text(json.dumps({"world": world, "reference": reference, "driver": args.driver,
                                         "episodes": args.episodes, "first_seed": args.first_seed,
                                         "expert_share": args.expert_share, "epochs": args.epochs,
                                         "hidden": list(hidden), "held_out_states": counts,
                                         "passing_car_listed": seen, "fits": results},
                                        indent=1) + "\n")


if __name__ == "__main__":
    main()
