"""What the CLI adds when an agent learns to drive: held-out lap evaluation during training,
with the best checkpoint kept.

Wiring only: the lap trials are :mod:`drivesim.evaluation`, the training loop is
:func:`agents.train`; this module joins them through the training callback. (The learning
curve is :func:`drivesim.plots.plot_learning_curve`, the evaluation table
:func:`drivesim.evaluation.evaluation_table`.)
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any, Sequence

from drivesim.plots import read_log

HELDOUT_FIELDS = ("step", "train_seconds", "wall_seconds", "completion", "mean_lap_time", "mean_lap_progress",
                  "mean_return", "collisions", "best")


class HeldoutEvaluator:
    """A training callback: every call, drive the current deterministic policy on held-out
    tracks, append a row to ``heldout.csv`` (and TensorBoard), and write ``best.pt`` whenever
    lap completion (then mean return) beats the best so far. ``run_trials(policy, tracks,
    env_id, env_kwargs)`` replaces the local lap trials (e.g. Ray tasks: ``train --ray``)."""

    def __init__(self, out_dir: str | Path, tracks: Sequence[str], env_kwargs: dict[str, Any] | None = None,
                 tensorboard: bool = True, echo=None, env_id: str = "drivesim/Track-v0", run_trials=None,
                 resume: bool = False):
        """``resume``: a resumed run appends to its heldout.csv, and its best.pt is replaced only
        by a policy better than the best row there."""
        self.out_dir = Path(out_dir)
        self.tracks = list(tracks)
        # the held-out env is the training env's one-track twin: its settings (friction, sensors...), not its track
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.best: tuple[float, float] | None = None
        self.rows: list[dict[str, Any]] = []
        self.echo = echo
        self.run_trials = run_trials or _local_lap_trials
        self._t0 = time.perf_counter()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._csv_path = self.out_dir / "heldout.csv"
        earlier = read_log(self._csv_path) if resume else []
        if earlier:
            self.best = max((r["completion"], r["mean_return"]) for r in earlier)
        else:
            with open(self._csv_path, "w", newline="") as fh:
                csv.writer(fh).writerow(HELDOUT_FIELDS)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.out_dir / "tb"))

    def __call__(self, state) -> bool:
        from drivesim.evaluation import summary

        stats = summary(self.run_trials(state.policy(), self.tracks, self.env_id, self.env_kwargs))
        key = (stats["completion"], stats["mean_return"])
        improved = self.best is None or key > self.best
        if improved and state.save_checkpoint is not None:
            self.best = key
            state.save_checkpoint(self.out_dir / "best.pt")
        row = {"step": state.steps, "train_seconds": round(state.train_seconds, 2),
               "wall_seconds": round(time.perf_counter() - self._t0, 2), **stats, "best": int(improved)}
        self.rows.append(row)
        with open(self._csv_path, "a", newline="") as fh:
            csv.DictWriter(fh, HELDOUT_FIELDS, extrasaction="ignore").writerow(row)
        if self._tb is not None:
            for name in ("completion", "mean_lap_time", "mean_return", "mean_lap_progress"):
                if not math.isnan(stats[name]):
                    self._tb.add_scalar(f"heldout/{name}", stats[name], state.steps)
            self._tb.flush()
        if self.echo is not None:
            lap = "-" if math.isnan(stats["mean_lap_time"]) else f"{stats['mean_lap_time']:.1f} s"
            self.echo(f"held-out @ {state.steps:,} steps: {stats['completion']:.0%} clean laps on {len(self.tracks)} "
                      f"tracks, mean lap {lap}, return {stats['mean_return']:.1f}{'  (best so far)' if improved else ''}")
        return False

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()


def _local_lap_trials(policy, tracks: Sequence[str], env_id: str, env_kwargs: dict[str, Any]):
    from drivesim.evaluation import lap_trials

    return lap_trials(lambda env: policy, tracks, env_id=env_id, **env_kwargs)
