"""What the CLI adds when an agent learns to drive: held-out lap evaluation during training
(with the best checkpoint kept), the learning-curve plot and the evaluation table.

Wiring only: the lap trials are :mod:`drivesim.evaluation`, the training loop is
:func:`agents.train`; this module joins them through the training callback.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any, Sequence

HELDOUT_FIELDS = ("step", "train_seconds", "wall_seconds", "completion", "mean_lap_time", "mean_lap_progress",
                  "mean_return", "collisions", "best")


def is_drivesim_env(env_id: str) -> bool:
    """True for ids whose env is a drivesim DriveEnv (registers drivesim's ids first)."""
    from drivesim.evaluation import is_drivesim_env as _is_drivesim_env

    return _is_drivesim_env(env_id)


def on_track(env_id: str, env_kwargs: dict[str, Any], track: str) -> tuple[str, dict[str, Any]]:
    """The env id and settings that drive ``track``: a random-track env (e.g. a checkpoint's
    training env) becomes its one-track twin, keeping every other setting."""
    kwargs = {k: v for k, v in env_kwargs.items() if k != "track_seed_range"}
    kwargs["track"] = track
    return env_id.replace("RandomTrack", "Track"), kwargs


class HeldoutEvaluator:
    """A training callback: every call, drive the current deterministic policy on held-out
    tracks, append a row to ``heldout.csv`` (and TensorBoard), and write ``best.pt`` whenever
    lap completion (then mean return) beats the best so far."""

    def __init__(self, out_dir: str | Path, tracks: Sequence[str], env_kwargs: dict[str, Any] | None = None,
                 tensorboard: bool = True, echo=None):
        self.out_dir = Path(out_dir)
        self.tracks = list(tracks)
        # the held-out env keeps the training env's settings (friction, sensors...), not its track
        self.env_kwargs = {k: v for k, v in (env_kwargs or {}).items() if k not in ("track", "track_seed_range", "render_mode")}
        self.best: tuple[float, float] | None = None
        self.rows: list[dict[str, Any]] = []
        self.echo = echo
        self._t0 = time.perf_counter()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._csv_path = self.out_dir / "heldout.csv"
        with open(self._csv_path, "w", newline="") as fh:
            csv.writer(fh).writerow(HELDOUT_FIELDS)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.out_dir / "tb"))

    def __call__(self, state) -> bool:
        from drivesim.evaluation import lap_trials, summary

        policy = state.policy()
        stats = summary(lap_trials(lambda env: policy, self.tracks, **self.env_kwargs))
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


def _read_csv(path: Path) -> list[dict[str, float]]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return [{k: float(v) if v not in ("", "nan") else math.nan for k, v in row.items()} for row in csv.DictReader(fh)]


def plot_learning_curve(run_dir: str | Path, png: str | Path, title: str = "") -> Path:
    """Episode return (with a moving average) and, where logged, held-out lap completion,
    both against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    run_dir = Path(run_dir)
    episodes = _read_csv(run_dir / "episodes.csv")
    heldout = _read_csv(run_dir / "heldout.csv")
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    if episodes:
        steps = np.array([e["step"] for e in episodes])
        returns = np.array([e["return"] for e in episodes])
        ax.plot(steps, returns, ".", ms=2, alpha=0.3, color="tab:blue", label="training episode return")
        window = max(1, min(100, len(returns) // 10))
        moving = np.convolve(returns, np.ones(window) / window, mode="valid")
        ax.plot(steps[window - 1:], moving, color="tab:blue", lw=2, label=f"moving average ({window} episodes)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if heldout:
        ax2 = ax.twinx()
        ax2.plot([h["step"] for h in heldout], [100 * h["completion"] for h in heldout], "o-", color="tab:green",
                 label="held-out clean-lap completion (%)")
        ax2.set_ylim(-2, 102)
        ax2.set_ylabel("held-out clean laps (%)")
        h2, l2 = ax2.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    if handles:
        ax.legend(handles, labels, loc="upper left", fontsize=8)
    ax.set_title(title or f"learning curve: {run_dir.name}")
    fig.tight_layout()
    png = Path(png)
    fig.savefig(png)
    plt.close(fig)
    return png


def evaluation_table(agent_trials, reference_trials, agent_name: str = "trained agent") -> tuple[str, dict[str, Any]]:
    """A Markdown table of the agent against the reference driver on the same tracks, and
    the same as a JSON-ready dict."""
    from drivesim.evaluation import relative_lap_times, summary

    a, r = summary(agent_trials), summary(reference_trials)
    rel = relative_lap_times(agent_trials, reference_trials)
    fmt = lambda v, spec: "-" if isinstance(v, float) and math.isnan(v) else format(v, spec)  # noqa: E731
    lines = [
        "| driver | tracks | clean laps | mean lap time (s) | mean return | collisions |",
        "|---|---|---|---|---|---|",
        f"| {agent_name} | {a['trials']} | {a['completion']:.0%} | {fmt(a['mean_lap_time'], '.2f')} | {a['mean_return']:.1f} | {a['collisions']} |",
        f"| reference driver | {r['trials']} | {r['completion']:.0%} | {fmt(r['mean_lap_time'], '.2f')} | {r['mean_return']:.1f} | {r['collisions']} |",
        "",
        "Lap time relative to the reference driver, on tracks both lapped: "
        + (f"mean {sum(rel) / len(rel):.3f}, worst {max(rel):.3f} ({len(rel)} tracks)" if rel else "no track lapped by both"),
        "",
        "| track | agent | agent lap (s) | reference lap (s) |",
        "|---|---|---|---|",
    ]
    for ta, tr in zip(agent_trials, reference_trials):
        verdict = "clean lap" if ta.completed else (f"collision at {ta.lap_progress:.0%}" if ta.collisions else f"{ta.lap_progress:.0%} of a lap")
        lines.append(f"| {ta.track} | {verdict} | {fmt(ta.lap_time, '.2f')} | {fmt(tr.lap_time, '.2f')} |")
    data = {"agent": a, "reference": r, "relative_lap_times": rel,
            "tracks": [{"agent": ta.to_dict(), "reference": tr.to_dict()} for ta, tr in zip(agent_trials, reference_trials)]}
    return "\n".join(lines) + "\n", _nan_to_none(data)


def _nan_to_none(value: Any) -> Any:
    """JSON has no NaN: an absent lap time is null."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nan_to_none(v) for v in value]
    return value
