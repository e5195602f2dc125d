"""The HTML report's per-run picture (matplotlib, Agg): the trajectory on the track map
coloured by speed with the collision point marked, and speed and clearance along the run.

One figure per process is made once and its artists' data replaced for each run: making a
figure and its axes' ticks costs several times more than drawing it, and a report draws one
picture per run. A 64-colour palette PNG per run (10-20 KB) keeps the builtin suite's report
a few MB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIG_SIZE = (10.0, 3.0)  # inches
DPI = 72
SPEED_COLOURS = "viridis"
MAP_POINTS = 400


class _RunFigure:
    """The figure and every artist it reuses."""

    def __init__(self):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure

        fig = Figure(figsize=FIG_SIZE, dpi=DPI)
        # fixed axes positions: tight_layout would double the drawing time
        self.map = fig.add_axes((0.005, 0.03, 0.31, 0.86))
        self.cax = fig.add_axes((0.325, 0.1, 0.008, 0.72))
        self.series = [fig.add_axes((0.445, 0.15, 0.24, 0.7)), fig.add_axes((0.745, 0.15, 0.24, 0.7))]
        m = self.map
        m.set_xticks([])
        m.set_yticks([])
        m.set_aspect("equal", adjustable="box")
        self.world = m.add_collection(LineCollection([], colors="0.35", linewidths=0.8))
        self.obstacles = m.add_collection(PolyCollection([], facecolors="#f08c1e", linewidths=0))
        self.path = m.add_collection(LineCollection([], cmap=SPEED_COLOURS, linewidths=1.8))
        self.path.set_array(np.zeros(0))
        # obstacles also as markers: a 1 m box is under a pixel on a 700 m track
        self.obstacle_marks, = m.plot([], [], "s", color="#f08c1e", mec="black", mew=0.4, ms=3.5, zorder=4)
        self.start, = m.plot([], [], "o", color="white", mec="black", ms=5, zorder=5, label="start")
        self.hit, = m.plot([], [], "X", color="red", mec="black", ms=10, zorder=6, label="collision")
        m.legend(handles=[self.start, self.hit], loc="upper right", fontsize=6, framealpha=0.7)
        self.colorbar = fig.colorbar(self.path, cax=self.cax)
        self.colorbar.set_label("speed (m/s)", fontsize=7)
        self.cax.tick_params(labelsize=6)
        self.lines, self.limits, self.margins, self.moments, self.spans, self.empty = [], [], [], [], [], []
        for ax, label in zip(self.series, ("speed (m/s)", "clearance (m)")):
            ax.set_xlabel("time (s)", fontsize=7)
            ax.set_ylabel(label, fontsize=7)
            ax.tick_params(labelsize=6)
            ax.locator_params(nbins=5)
            ax.grid(alpha=0.3)
            self.lines.append(ax.plot([], [], lw=1.0, color="#1f5fbf")[0])
            self.limits.append(ax.plot([], [], color="red", lw=0.8, ls="--", label="criterion")[0])
            self.margins.append(ax.plot([], [], color="0.5", lw=0.8, ls=":", label="wall margin")[0])
            self.moments.append(ax.plot([], [], color="red", lw=0.8, label="failing moment")[0])
            self.spans.append(ax.add_patch(matplotlib.patches.Rectangle((0, 0), 0, 0, color="orange", alpha=0.18,
                                                                        lw=0, label="clip")))
            self.empty.append(ax.text(0.5, 0.5, "not measured by this env", ha="center", va="center", fontsize=8,
                                      transform=ax.transAxes))
        fig.legend(handles=[self.limits[-1], self.margins[-1], self.moments[-1], self.spans[-1]], fontsize=7,
                   loc="upper center", ncol=4, bbox_to_anchor=(0.715, 1.0), frameon=False)
        self.fig = fig
        self.canvas = FigureCanvasAgg(fig)

    def _world(self, world: dict) -> None:
        lines = [np.vstack([e, e[:1]]) for e in world.get("edges", [])] + list(world.get("lines", []))
        self.world.set_segments(lines)
        obstacles = list(world.get("obstacles", []))
        self.obstacles.set_verts(obstacles)
        centres = np.array([np.mean(o, axis=0) for o in obstacles]).reshape(-1, 2)
        self.obstacle_marks.set_data(centres[:, 0], centres[:, 1])
        self.map.set_title(world.get("name") or "trajectory", fontsize=8)

    def _path(self, traj: dict) -> None:
        x, y, v = (np.asarray(traj[k], dtype=float) for k in ("x", "y", "speed"))
        ok = np.isfinite(x) & np.isfinite(y)
        x, y, v = x[ok], y[ok], np.abs(np.nan_to_num(v[ok]))
        coll = np.nan_to_num(np.asarray(traj["collisions"], dtype=float)[ok], nan=0.0)
        hit = np.flatnonzero(coll > coll[0]) if len(coll) else []
        self.hit.set_data(x[hit[:1]], y[hit[:1]])
        # at most MAP_POINTS points: a segment is a matplotlib Path, and more are not seen
        keep = np.unique(np.r_[np.linspace(0, len(x) - 1, min(len(x), MAP_POINTS)).astype(int), hit[:1]]) if len(x) else []
        x, y, v = x[keep], y[keep], v[keep]
        pts = np.stack([x, y], axis=1)
        self.path.set_segments(np.stack([pts[:-1], pts[1:]], axis=1) if len(pts) >= 2 else [])
        self.path.set_array(v[1:] if len(v) >= 2 else np.zeros(0))
        self.path.set_clim(0.0, max(1.0, float(v.max()) if len(v) else 1.0))
        self.start.set_data(x[:1], y[:1])
        world = traj.get("world") or {}
        every = [pts] + [np.asarray(e) for e in world.get("edges", [])] + [np.asarray(o) for o in world.get("obstacles", [])]
        every = np.concatenate([p.reshape(-1, 2) for p in every if len(p)]) if any(len(p) for p in every) else np.zeros((1, 2))
        lo, hi = every.min(axis=0), every.max(axis=0)
        pad = 0.04 * max(float((hi - lo).max()), 1.0)
        self.map.set_xlim(lo[0] - pad, hi[0] + pad)
        self.map.set_ylim(lo[1] - pad, hi[1] + pad)

    def _series(self, i: int, t: np.ndarray, values: np.ndarray, limit, margin, clip, moment) -> None:
        ax = self.series[i]
        ok = np.isfinite(values)
        self.empty[i].set_visible(not ok.any())
        if not ok.any():
            limit = margin = None
        self.lines[i].set_data(t[ok], values[ok])
        t_end = float(t[-1]) if len(t) else 1.0
        hi = float(values[ok].max()) if ok.any() else 1.0
        lo = float(values[ok].min()) if ok.any() else 0.0
        for line, level in ((self.limits[i], limit), (self.margins[i], margin)):
            line.set_data(([0, t_end], [level, level]) if level is not None else ([], []))
            if level is not None:
                hi, lo = max(hi, level), min(lo, level)
        span = self.spans[i]
        span.set_visible(clip is not None)
        if clip is not None:
            span.set_bounds(clip["start"], lo - 1e3, clip["end"] - clip["start"], hi - lo + 2e3)
        self.moments[i].set_data(([moment, moment], [lo - 1e3, hi + 1e3]) if moment is not None else ([], []))
        pad = 0.06 * max(hi - lo, 1e-3)
        ax.set_xlim(0.0, max(t_end, 1e-3))
        ax.set_ylim(lo - pad, hi + pad)

    def draw(self, traj: dict, criteria: dict, clip, moment, margin) -> np.ndarray:
        self._world(traj.get("world") or {})
        self._path(traj)
        t = np.asarray(traj["time"], dtype=float)
        self._series(0, t, np.asarray(traj["speed"], dtype=float), criteria.get("min_mean_speed"), None, clip, moment)
        self._series(1, t, np.asarray(traj["clearance"], dtype=float), criteria.get("min_clearance"), margin, clip,
                     moment)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3]


_FIGURE: _RunFigure | None = None


def prepare() -> None:
    """Import matplotlib and make the figure now (before forking workers that will draw)."""
    global _FIGURE
    if _FIGURE is None:
        _FIGURE = _RunFigure()


def run_figure(path: str | Path, traj: dict, criteria: dict, clip: dict | None = None,
               moment: float | None = None, margin: float | None = None) -> None:
    """Write the picture of one run to ``path`` (PNG). ``traj`` is a run's
    ``RunResult.trajectory``; ``criteria`` its scenario's (thresholds drawn dashed);
    ``clip`` the clip window (shaded); ``moment`` the failing moment; ``margin`` the wall
    margin (dotted)."""
    from PIL import Image

    prepare()
    rgb = _FIGURE.draw(traj, criteria, clip, moment, margin)
    # straight from Agg's buffer to a palette PNG (no intermediate RGBA PNG to encode and decode)
    Image.fromarray(np.ascontiguousarray(rgb)).quantize(colors=64, method=Image.Quantize.FASTOCTREE).save(path, format="PNG")
