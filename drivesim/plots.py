"""Plots of a driving run: the learning curve of a training run directory.

:func:`plot_learning_curve` reads the run's ``episodes.csv`` (columns ``step`` and ``return``,
one row per training episode, as ``agents.train`` writes it) and, where present,
``heldout.csv`` (columns ``step`` and ``completion``, the held-out lap checks that
``drivesim train --heldout`` writes; with ``--heldout-randomize`` also ``randomized_completion``,
the same tracks in a randomised world, drawn as a second line). It knows those file formats, not the packages that
write them, so ``bench/`` and the CLI use it alike. matplotlib is imported when called.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

__all__ = ["plot_learning_curve", "read_log"]


def read_log(path: Path) -> list[dict[str, float]]:
    """The rows of a run's CSV log (episodes.csv, heldout.csv) as floats (blank or nan -> NaN);
    no rows for a file that does not exist."""
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return [{k: float(v) if v not in ("", "nan") else math.nan for k, v in row.items()} for row in csv.DictReader(fh)]


def plot_learning_curve(run_dir: str | Path, png: str | Path, title: str = "") -> Path:
    """Episode return (with a moving average) and, where logged, held-out lap completion (on
    the plain and, where logged, the randomised held-out set), against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    run_dir = Path(run_dir)
    episodes = read_log(run_dir / "episodes.csv")
    heldout = read_log(run_dir / "heldout.csv")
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
        randomized = "randomized_completion" in heldout[0]
        ax2.plot([h["step"] for h in heldout], [100 * h["completion"] for h in heldout], "o-", color="tab:green",
                 label=f"held-out clean-lap completion{', plain tracks' if randomized else ''} (%)")
        if randomized:
            ax2.plot([h["step"] for h in heldout], [100 * h["randomized_completion"] for h in heldout], "s--",
                     color="tab:red", label="held-out clean-lap completion, randomised world (%)")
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
