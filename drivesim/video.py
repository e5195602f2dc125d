"""Headless video: episodes to H.264 mp4 files that play in web browsers and notebooks.

Frames are piped to the libx264 encoder of imageio-ffmpeg's bundled ffmpeg (yuv420p, even
dimensions, ``+faststart``). If that ffmpeg cannot be used, OpenCV's ``mp4v`` writer is the
fallback (with a warning: mp4v files do not play in browsers).
"""

from __future__ import annotations

import functools
import os
import subprocess
import time
import warnings
from typing import Any, Callable

import numpy as np

from .atomic import temp_path

__all__ = ["VideoWriter", "record_episode"]


@functools.lru_cache(maxsize=8)
def encoder_works(codec: str = "libx264") -> bool:
    """Whether imageio-ffmpeg's bundled ffmpeg can encode with ``codec`` (a tiny test encode,
    run once per process and codec)."""
    try:
        import imageio_ffmpeg

        exe = imageio_ffmpeg.get_ffmpeg_exe()
        cmd = [exe, "-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i", "color=c=black:s=32x32:d=0.1",
               "-c:v", codec, "-pix_fmt", "yuv420p", "-f", "null", "-"]
        return subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, timeout=60).returncode == 0
    except Exception:
        return False


class VideoWriter:
    """Write RGB ``uint8`` frames of one size to an mp4 at ``fps`` frames per second.

    ``codec`` is the ffmpeg encoder (``"libx264"``); ``preset`` and ``crf`` are libx264's. The
    default ``"ultrafast"`` encodes a 400x400 frame in about 1 ms of CPU (``"veryfast"``: 1.6 ms)
    for files about 4x larger (~1 MB a minute at 400x400); pass ``preset="veryfast"`` for small files.
    ``writer.codec`` tells what was used (``"libx264"`` or ``"mp4v"``). Use as a context manager
    or call :meth:`close`.

    The frames go to a temporary file beside ``path``, which replaces ``path`` only when
    :meth:`close` finishes the file: an exception or interrupt inside the ``with`` block
    (or :meth:`abort`) deletes it, so an existing video is never left truncated or unplayable.
    """

    def __init__(self, path: str | os.PathLike, fps: float, codec: str = "libx264", preset: str = "ultrafast",
                 crf: int = 23):
        self.path = os.fspath(path)
        self.fps = float(fps)
        self.codec_wanted = codec
        self.preset = preset
        self.crf = int(crf)
        self.codec: str | None = None
        self.size: tuple[int, int] | None = None
        self.frames = 0
        self._gen = None
        self._cv = None
        self._tmp = os.fspath(temp_path(self.path))

    def _open(self, w: int, h: int) -> None:
        self.size = (w, h)
        d = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(d, exist_ok=True)
        try:
            import imageio_ffmpeg

            if not encoder_works(self.codec_wanted):
                raise RuntimeError(f"the bundled ffmpeg has no working {self.codec_wanted!r} encoder")
            gen = imageio_ffmpeg.write_frames(
                self._tmp, (w, h), fps=self.fps, codec=self.codec_wanted, pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                quality=None, macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-preset", self.preset, "-crf", str(self.crf), "-movflags", "+faststart"])
            gen.send(None)
            self._gen = gen
            self.codec = self.codec_wanted
        except Exception as err:  # no usable ffmpeg: fall back to OpenCV
            import cv2

            warnings.warn(f"drivesim.video: {self.codec_wanted} via imageio-ffmpeg failed ({err}); "
                          "falling back to OpenCV mp4v, which web browsers do not play", RuntimeWarning, stacklevel=3)
            self._cv = cv2.VideoWriter(self._tmp, cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._cv.isOpened():
                raise RuntimeError(f"drivesim.video: cannot open a video writer for {self.path}") from err
            self.codec = "mp4v"

    def write(self, frame: np.ndarray) -> None:
        """Append one (H, W, 3) RGB uint8 frame (odd sizes are padded to even by one pixel)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"drivesim.video: frames must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        h, w = frame.shape[:2]
        if h % 2 or w % 2:
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            h, w = frame.shape[:2]
        if self.size is None:
            self._open(w, h)
        elif (w, h) != self.size:
            raise ValueError(f"drivesim.video: frame size changed from {self.size} to {(w, h)}")
        if self._gen is not None:
            self._gen.send(np.ascontiguousarray(frame))
        else:
            import cv2

            self._cv.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def _finish_encoder(self) -> bool:
        opened = self._gen is not None or self._cv is not None
        if self._gen is not None:
            gen, self._gen = self._gen, None
            gen.close()
        if self._cv is not None:
            self._cv.release()
            self._cv = None
        return opened

    def close(self) -> None:
        """Finish the file and move it to ``path`` (replacing any file there)."""
        try:
            opened = self._finish_encoder()
            if opened and self.frames and (not os.path.exists(self._tmp) or os.path.getsize(self._tmp) == 0):
                raise RuntimeError(f"drivesim.video: the encoder wrote nothing to {self.path}")
            if opened:
                os.replace(self._tmp, self.path)
        except BaseException:
            self._remove_tmp()
            raise

    def abort(self) -> None:
        """Stop without writing ``path``: the partial temporary file is deleted."""
        try:
            self._finish_encoder()
        except Exception:  # the encoder may have died with the interrupt; the file goes anyway
            pass
        finally:
            self._remove_tmp()

    def _remove_tmp(self) -> None:
        try:
            os.unlink(self._tmp)
        except OSError:
            pass

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def record_episode(env, policy: Callable[[Any], Any], path: str | os.PathLike, seed: int | None = None,
                   progress: bool = True, max_steps: int | None = None, codec: str = "libx264",
                   preset: str = "ultrafast", crf: int = 23) -> dict[str, Any]:
    """Run one episode of ``env`` (created with ``render_mode="rgb_array"``) with ``policy``
    (a callable ``obs -> action``; its ``reset()`` is called first if it has one) and write
    every step's frame to ``path`` as an H.264 mp4 at ``env.metadata["render_fps"]``.

    Returns a summary: ``path``, ``frames``, ``steps``, ``return``, ``terminated``,
    ``truncated``, ``fps``, ``codec``, ``seconds`` (wall) and the last ``info``.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("drivesim.video.record_episode: the env must be made with render_mode='rgb_array'")
    fps = env.metadata.get("render_fps") or 20
    limit = max_steps
    if limit is None:
        cfg = getattr(env.unwrapped, "config", None)
        limit = getattr(cfg, "max_steps", None)
    if limit is None and getattr(env, "spec", None) is not None:
        limit = env.spec.max_episode_steps
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=limit, unit="frame", desc=os.path.basename(os.fspath(path)), leave=False)
    ret = 0.0
    steps = 0
    terminated = truncated = False
    with VideoWriter(path, fps, codec=codec, preset=preset, crf=crf) as writer:
        writer.write(env.render())
        while not (terminated or truncated):
            if max_steps is not None and steps >= max_steps:
                break
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            ret += float(reward)
            steps += 1
            writer.write(env.render())
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return {"path": os.fspath(path), "frames": writer.frames, "steps": steps, "return": ret, "terminated": terminated,
            "truncated": truncated, "fps": fps, "codec": writer.codec, "seconds": time.perf_counter() - t0,
            "info": info}
