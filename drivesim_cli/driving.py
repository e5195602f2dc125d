"""What the CLI adds when an agent learns to drive: held-out lap evaluation during training,
with the best checkpoint kept.

Wiring only: the lap trials are :mod:`drivesim.evaluation`, the training loop is
:func:`agents.train`; this module joins them through the training callback. (The learning
curve is :func:`drivesim.plots.plot_learning_curve`, the evaluation table
:func:`drivesim.evaluation.evaluation_table`.)
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path
from typing import Any, Sequence

from drivesim.plots import read_log
from drivesim_cli import CLIError

HELDOUT_FIELDS = ("step", "train_seconds", "wall_seconds", "completion", "mean_lap_time", "mean_lap_progress",
                  "mean_return", "collisions", "best")
#: the summary keys logged once more for the randomised held-out set, as ``randomized_KEY``
SUMMARY_KEYS = ("completion", "mean_lap_time", "mean_lap_progress", "mean_return", "collisions")
RANDOMIZED_FIELDS = (*HELDOUT_FIELDS[:-1], *(f"randomized_{k}" for k in SUMMARY_KEYS), "score", "best")


class HeldoutEvaluator:
    """A training callback: every call, drive the current deterministic policy on held-out
    tracks, append a row to ``heldout.csv`` (and TensorBoard), and write ``best.pt`` whenever
    lap completion (then mean return) beats the best so far. ``run_trials(policy, tracks,
    env_id, env_kwargs)`` replaces the local lap trials (e.g. Ray tasks: ``train --ray``).

    With ``randomize`` (a ``randomize=`` preset or table other than ``"none"``) the tracks are
    driven twice: plain (the run's settings without ``randomize``) and with ``randomize``; the
    plain set fills the usual columns, the randomised one the ``randomized_*`` columns, and
    ``best.pt`` follows the ``score``: the smaller of the two completions (a robust driver has
    to lap both), then the mean of the two mean returns. Without it nothing changes: the
    tracks are driven once with the run's own settings."""

    def __init__(self, out_dir: str | Path, tracks: Sequence[str], env_kwargs: dict[str, Any] | None = None,
                 tensorboard: bool = True, echo=None, env_id: str = "drivesim/Track-v0", run_trials=None,
                 resume: bool = False, randomize: Any = None):
        """``resume``: a resumed run appends to its heldout.csv, and its best.pt is replaced only
        by a policy better than the best row there. Raises ValueError for a ``randomize`` the
        env refuses, or one that does not match a resumed run's heldout.csv."""
        from drivesim.evaluation import randomized_settings

        self.out_dir = Path(out_dir)
        self.tracks = list(tracks)
        # the held-out env is the training env's one-track twin: its settings (friction, sensors...), not its track
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.randomize = None if randomize in (None, "none") else randomize
        self.worlds = {"": self.env_kwargs}  # column prefix -> settings of that held-out set
        if self.randomize is not None:
            self.worlds = {"": randomized_settings(self.env_kwargs, "none"),
                           "randomized_": randomized_settings(self.env_kwargs, self.randomize)}
            _check_settings(env_id, self.worlds["randomized_"], self.tracks[0])
        self.fields = HELDOUT_FIELDS if self.randomize is None else RANDOMIZED_FIELDS
        self.best: tuple[float, float] | None = None
        self.rows: list[dict[str, Any]] = []
        self.echo = echo
        self.run_trials = run_trials or _local_lap_trials
        self._t0 = time.perf_counter()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._csv_path = self.out_dir / "heldout.csv"
        earlier = read_log(self._csv_path) if resume else []
        if earlier:
            if ("randomized_completion" in earlier[0]) != (self.randomize is not None):
                raise ValueError(f"{self._csv_path} was written {'with' if self.randomize is None else 'without'} a "
                                 f"randomised held-out set: resume it {'with' if self.randomize is None else 'without'} "
                                 "--heldout-randomize, as it was trained")
            self.best = max(self._key(r) for r in earlier)
        else:
            with open(self._csv_path, "w", newline="") as fh:
                csv.writer(fh).writerow(self.fields)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.out_dir / "tb"))

    def _key(self, row: dict[str, Any]) -> tuple[float, float]:
        """What best.pt follows: (completion, mean return), or with a randomised set (score,
        mean of the two mean returns)."""
        if self.randomize is None:
            return row["completion"], row["mean_return"]
        return (min(row["completion"], row["randomized_completion"]),
                (row["mean_return"] + row["randomized_mean_return"]) / 2)

    def __call__(self, state) -> bool:
        from drivesim.evaluation import summary

        policy = state.policy()
        row: dict[str, Any] = {"step": state.steps, "train_seconds": round(state.train_seconds, 2)}
        for prefix, settings in self.worlds.items():
            stats = summary(self.run_trials(policy, self.tracks, self.env_id, settings))
            row.update({prefix + k: stats[k] for k in SUMMARY_KEYS})
        key = self._key(row)
        improved = self.best is None or key > self.best
        if improved and state.save_checkpoint is not None:
            self.best = key
            state.save_checkpoint(self.out_dir / "best.pt")
        row.update(wall_seconds=round(time.perf_counter() - self._t0, 2), score=key[0], best=int(improved))
        self.rows.append(row)
        with open(self._csv_path, "a", newline="") as fh:
            csv.DictWriter(fh, self.fields, extrasaction="ignore").writerow(row)
        if self._tb is not None:
            for prefix in self.worlds:
                for name in ("completion", "mean_lap_time", "mean_return", "mean_lap_progress"):
                    if not math.isnan(row[prefix + name]):
                        self._tb.add_scalar(f"heldout/{prefix}{name}", row[prefix + name], state.steps)
            self._tb.flush()
        if self.echo is not None:
            self.echo(self._line(row, improved))
        return False

    def _line(self, row: dict[str, Any], improved: bool) -> str:
        lap = "-" if math.isnan(row["mean_lap_time"]) else f"{row['mean_lap_time']:.1f} s"
        randomized = ("" if self.randomize is None else
                      f", {row['randomized_completion']:.0%} with randomize={self.randomize!r}")
        return (f"held-out @ {row['step']:,} steps: {row['completion']:.0%} clean laps on {len(self.tracks)} tracks"
                f"{randomized}, mean lap {lap}, return {row['mean_return']:.1f}{'  (best so far)' if improved else ''}")

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()


def _check_settings(env_id: str, settings: dict[str, Any], track: str) -> None:
    """The held-out env with ``settings`` can be made (a ``randomize`` that also sets a keyword
    the run gives, e.g. ``friction``, cannot): else ValueError naming the problem."""
    from drivesim import check_env_kwargs, fixed_track_env

    check_env_kwargs(*fixed_track_env(env_id, settings, track))


def add_heldout_randomize_argument(p) -> None:
    p.add_argument("--heldout-randomize", metavar="SPEC",
                   help="with --heldout: drive the held-out tracks twice, plain (the env's settings without randomize) "
                        "and with randomize=SPEC (a preset, mild or full, or a JSON table), both logged to heldout.csv "
                        "(randomized_* columns) and TensorBoard; best.pt then follows the smaller of the two "
                        "completions. Default: once, with the env's own settings")


def heldout_randomize(text: str | None):
    """--heldout-randomize: None (off), a preset name, or a parsed JSON table."""
    if text is None or text == "none":
        return None
    if not text.lstrip().startswith("{"):
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise CLIError(f"--heldout-randomize is not a preset name nor a valid JSON table: {err}") from None


def _local_lap_trials(policy, tracks: Sequence[str], env_id: str, env_kwargs: dict[str, Any]):
    from drivesim.evaluation import lap_trials

    return lap_trials(lambda env: policy, tracks, env_id=env_id, **env_kwargs)
