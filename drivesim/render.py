"""Headless top-down rendering with OpenCV (no display, no GL): RGB ``uint8`` frames.

Two views: ``"track"`` draws the whole track (its static layer is drawn once per track and
copied each frame); ``"chase"`` follows the car with its heading pointing up.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .tracks import Track

__all__ = ["Renderer"]

GRASS = (58, 110, 52)
ASPHALT = (72, 72, 76)
WALL = (230, 230, 230)
KERB = (200, 40, 40)
OBSTACLE = (235, 150, 30)
CAR = (30, 120, 230)
CAR_HIT = (230, 30, 30)
TRAFFIC = (240, 240, 250)
TRAFFIC_STOPPED = (150, 150, 160)
TRAIL = (250, 220, 90)
RAY = (120, 230, 120)
RAY_NEAR = (250, 80, 60)
TEXT = (255, 255, 255)
START = (255, 255, 255)

_SHIFT = 4  # fixed-point bits for sub-pixel anti-aliased drawing
_ONE = 1 << _SHIFT


class Renderer:
    """Draws a :class:`drivesim.env.DriveEnv` (``size`` = (width, height) pixels)."""

    def __init__(self, size: tuple[int, int] = (400, 400), view: str = "track", chase_span: float = 80.0):
        self.w, self.h = int(size[0]), int(size[1])
        self.view = view
        self.chase_scale = min(self.w, self.h) / chase_span  # px per metre in the chase view
        self.track: Track | None = None
        self._bg = None
        self._grass = None

    # -- static layer ------------------------------------------------------------------
    def set_track(self, track: Track) -> None:
        self.track = track
        left, right = track.edges()
        a_left = _area(left)
        a_right = _area(right)
        self._outer, self._inner = (left, right) if abs(a_left) > abs(a_right) else (right, left)
        left2, right2 = track.edges(track.half_width + 0.6)  # the walls' far faces (0.6 m drawn)
        self._outer2, self._inner2 = (left2, right2) if abs(a_left) > abs(a_right) else (right2, left2)
        self._obstacles = [ob.corners() for ob in track.obstacles]
        sx, sy, sh = track.start_pose
        n = (-math.sin(sh), math.cos(sh))
        hw = track.half_width
        self._start_line = np.array([[sx + n[0] * hw, sy + n[1] * hw], [sx - n[0] * hw, sy - n[1] * hw]])
        xmin, ymin, xmax, ymax = track.bounds(margin=4.0)
        pad = 6
        self.scale = min((self.w - 2 * pad) / (xmax - xmin), (self.h - 2 * pad) / (ymax - ymin))
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        # world -> pixel: u = s*(x - cx) + w/2, v = -s*(y - cy) + h/2
        self._track_m = np.array([[self.scale, 0.0, -self.scale * cx + self.w / 2],
                                  [0.0, -self.scale, self.scale * cy + self.h / 2]])
        self._bg = None
        if self.view == "track":
            self._bg = np.empty((self.h, self.w, 3), np.uint8)
            self._draw_static(self._bg, self._track_m, self.scale)

    def _draw_static(self, img: np.ndarray, m: np.ndarray, scale: float) -> None:
        img[:] = GRASS
        outer = _px(self._outer, m)
        inner = _px(self._inner, m)
        cv2.fillPoly(img, [outer], ASPHALT, cv2.LINE_AA, _SHIFT)
        cv2.fillPoly(img, [inner], GRASS, cv2.LINE_AA, _SHIFT)
        th = max(1, int(round(scale * 0.6)))
        cv2.polylines(img, [outer, inner], True, WALL, th, cv2.LINE_AA, _SHIFT)
        cv2.line(img, *[tuple(p) for p in _px(self._start_line, m)], START, max(1, th), cv2.LINE_AA, _SHIFT)
        for c in self._obstacles:
            cv2.fillPoly(img, [_px(c, m)], OBSTACLE, cv2.LINE_AA, _SHIFT)

    def _draw_static_near(self, img: np.ndarray, m: np.ndarray, scale: float, x: float, y: float) -> None:
        """The chase view's static layer: only the stretches of track within sight, drawn as
        strips (cheap whatever the track's size)."""
        track = self.track
        c = track.centerline
        reach = math.hypot(self.w, self.h) / scale * 0.7 + track.width
        near = (c[:, 0] - x) ** 2 + (c[:, 1] - y) ** 2 < reach * reach
        idx = np.flatnonzero(near)
        if len(idx):
            n = len(c)
            breaks = np.flatnonzero(np.diff(idx) > 1)
            runs = np.split(idx, breaks + 1)
            if len(runs) > 1 and runs[0][0] == 0 and runs[-1][-1] == n - 1:
                runs = [np.concatenate([runs[-1], runs[0]])] + runs[1:-1]
            wall_w = max(1, int(round(scale * 0.6)))
            strips, walls, closed_walls = [], [], []
            for r in runs:
                closed = len(r) == n
                ext = r if closed else np.concatenate([[r[0] - 1], r, [r[-1] + 1]]) % n
                o = _px(self._outer[ext], m)
                i = _px(self._inner[ext], m)
                if closed:
                    cv2.fillPoly(img, [o], ASPHALT, cv2.LINE_AA, _SHIFT)
                    cv2.fillPoly(img, [i], GRASS, cv2.LINE_AA, _SHIFT)
                    closed_walls += [o, i]
                else:
                    strips.append(np.concatenate([o, i[::-1]]))
                    # walls as thin filled strips: much cheaper than thick anti-aliased lines
                    walls.append(np.concatenate([o, _px(self._outer2[ext], m)[::-1]]))
                    walls.append(np.concatenate([i, _px(self._inner2[ext], m)[::-1]]))
            if strips:
                cv2.fillPoly(img, strips, ASPHALT, cv2.LINE_AA, _SHIFT)
            for wall in walls:
                cv2.fillPoly(img, [wall], WALL, cv2.LINE_AA, _SHIFT)
            if closed_walls:
                cv2.polylines(img, closed_walls, True, WALL, wall_w, cv2.LINE_AA, _SHIFT)
        cv2.line(img, *[tuple(p) for p in _px(self._start_line, m)], START, max(1, int(round(scale * 0.6))),
                 cv2.LINE_AA, _SHIFT)
        for corners in self._obstacles:
            cv2.fillPoly(img, [_px(corners, m)], OBSTACLE, cv2.LINE_AA, _SHIFT)

    # -- per frame ---------------------------------------------------------------------
    def draw(self, env) -> np.ndarray:
        if env.track is not self.track:
            self.set_track(env.track)
        body = env.car.body
        x, y = body.position
        ang = body.angle
        if self.view == "track":
            frame = self._bg.copy()
            m = self._track_m
            scale = self.scale
        else:
            scale = self.chase_scale
            # rotate so that the heading points up, car at 60% of the height
            c, s = math.cos(ang - math.pi / 2), math.sin(ang - math.pi / 2)
            # pixel = S * R(-theta) * (p - car) (with y flipped) + anchor
            m = np.array([[scale * c, scale * s, 0.0], [scale * s, -scale * c, 0.0]])
            ax, ay = self.w / 2, self.h * 0.62
            m[0, 2] = ax - (m[0, 0] * x + m[0, 1] * y)
            m[1, 2] = ay - (m[1, 0] * x + m[1, 1] * y)
            if self._grass is None:
                self._grass = np.empty((self.h, self.w, 3), np.uint8)
                self._grass[:] = GRASS
            frame = self._grass.copy()
            self._draw_static_near(frame, m, scale, x, y)
        lw = max(1, int(round(min(self.w, self.h) / 300)))
        # trail
        trail = env.trail[-600:]
        if len(trail) > 1:
            cv2.polylines(frame, [_px(np.asarray(trail), m)], False, TRAIL, lw, cv2.LINE_AA, _SHIFT)
        # rays
        rays = env.last_rays
        if rays is not None:
            r = env.config.ray_range
            angs = env.sensor.angles + ang
            d = np.asarray(rays) * r
            ends = np.stack([x + d * np.cos(angs), y + d * np.sin(angs)], axis=1)
            o = _px(np.array([[x, y]]), m)[0]
            e = _px(ends, m)
            for k in range(len(d)):
                col = RAY_NEAR if d[k] < 0.25 * r else RAY
                cv2.line(frame, (int(o[0]), int(o[1])), (int(e[k, 0]), int(e[k, 1])), col, 1, cv2.LINE_AA, _SHIFT)
        fleet = getattr(env, "fleet", None)
        if fleet is not None and fleet.n:
            self._draw_traffic(frame, fleet, m)
        # car (drawn at least 6 px long so that it stays visible on large tracks)
        p = env.car.p
        grow = max(1.0, 6.0 / (p.length * scale))
        hl, hw = p.length / 2 * grow, p.width / 2 * grow
        c, s = math.cos(ang), math.sin(ang)
        body_pts = np.array([[x + c * hl - s * hw, y + s * hl + c * hw], [x - c * hl - s * hw, y - s * hl + c * hw],
                             [x - c * hl + s * hw, y - s * hl - c * hw], [x + c * hl + s * hw, y + s * hl - c * hw]])
        hit = env.contacts.touching > 0
        cv2.fillPoly(frame, [_px(body_pts, m)], CAR_HIT if hit else CAR, cv2.LINE_AA, _SHIFT)
        nose = np.array([[x + c * hl * 0.9, y + s * hl * 0.9], [x + c * hl * 0.3, y + s * hl * 0.3]])
        q = _px(nose, m)
        cv2.line(frame, tuple(q[0]), tuple(q[1]), TEXT, lw, cv2.LINE_AA, _SHIFT)
        self._readout(frame, env)
        return frame

    def _draw_traffic(self, frame: np.ndarray, fleet, m: np.ndarray) -> None:
        """The traffic cars as boxes with a dark nose line; stopped (desired speed 0) ones grey."""
        boxes = fleet.corners()  # (n, 4, 2)
        px = _px(boxes.reshape(-1, 2), m).reshape(-1, 4, 2)
        stopped = fleet.behaviour[:, 0] <= 0.0
        for k in range(len(px)):
            cv2.fillPoly(frame, [px[k]], TRAFFIC_STOPPED if stopped[k] else TRAFFIC, cv2.LINE_AA, _SHIFT)
        nose = (boxes[:, 0] + boxes[:, 3]) / 2  # the front edge's midpoint
        mid = boxes.mean(axis=1)
        q0, q1 = _px(nose, m), _px(0.4 * nose + 0.6 * mid, m)
        for k in range(len(px)):
            cv2.line(frame, tuple(q0[k]), tuple(q1[k]), (40, 40, 40), 1, cv2.LINE_AA, _SHIFT)

    def _readout(self, frame: np.ndarray, env) -> None:
        fs = max(0.35, min(self.w, self.h) / 900)
        th = 1
        speed = env.car.speed * 3.6
        progress = env.progress
        lap_time = env.time - progress.lap_start
        lines = [f"{speed:5.0f} km/h", f"lap {progress.laps + 1}  {lap_time:5.1f} s"]
        if progress.lap_times:
            lines.append(f"last {progress.lap_times[-1]:5.1f} s")
        y0 = int(16 * fs / 0.45)
        box_h = y0 * len(lines) + 6
        box_w = int(140 * fs / 0.45)
        sub = frame[2:2 + box_h, 2:2 + box_w]
        sub[:] = (sub * 0.45).astype(np.uint8)
        for i, text in enumerate(lines):
            cv2.putText(frame, text, (6, y0 * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX, fs, TEXT, th, cv2.LINE_AA)


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _px(p: np.ndarray, m: np.ndarray) -> np.ndarray:
    """World points (n, 2) -> fixed-point pixel coordinates (n, 2) int32."""
    q = p @ m[:, :2].T + m[:, 2]
    return np.round(q * _ONE).astype(np.int32)
