"""Headless rendering, H.264 video and the `drivesim render` command."""

import imageio_ffmpeg
import numpy as np
import pytest
import gymnasium as gym

import drivesim
from drivesim.video import VideoWriter, record_episode
from drivesim_cli import main


def read_video(path):
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    frames = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for f in gen]
    return meta, frames


@pytest.mark.parametrize("view", ["track", "chase"])
def test_render_shape_dtype_and_content(view):
    env = gym.make("drivesim/Track-v0", render_mode="rgb_array", render_view=view, render_size=(320, 240), track="hairpins")
    obs, _ = env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (240, 320, 3) and f0.dtype == np.uint8
    for _ in range(30):
        env.step([0.0, 1.0])
    f1 = env.render()
    assert f1.shape == (240, 320, 3)
    assert not np.array_equal(f0, f1)  # the car moved (and the readout changed)
    assert len(np.unique(f1.reshape(-1, 3), axis=0)) > 10  # track, grass, car, rays, text


def test_render_without_render_mode_returns_none():
    env = drivesim.DriveEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning):
        assert env.render() is None


def test_random_track_renders_its_new_track():
    env = gym.make("drivesim/RandomTrack-v0", render_mode="rgb_array", render_size=128)
    env.reset(seed=0)
    a = env.render()
    env.reset(seed=1)
    b = env.render()
    assert a.shape == b.shape == (128, 128, 3) and not np.array_equal(a, b)


def test_record_episode_writes_h264_with_every_frame(tmp_path):
    env = gym.make("drivesim/Track-v0", render_mode="rgb_array", render_size=160, max_steps=25)
    out = tmp_path / "ep.mp4"
    result = record_episode(env, drivesim.ReferenceDriver(env), out, seed=0, progress=False)
    assert result["codec"] == "libx264" and result["frames"] == 26 and result["steps"] == 25 and result["truncated"]
    meta, frames = read_video(out)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(20.0) and meta["size"] == (160, 160)
    assert len(frames) == 26
    # faststart: the moov atom comes before the media data, so browsers can stream it
    data = out.read_bytes()
    assert 0 <= data.find(b"moov") < data.find(b"mdat")


def test_video_writer_pads_odd_sizes_and_rejects_bad_frames(tmp_path):
    with VideoWriter(tmp_path / "odd.mp4", fps=10) as w:
        for k in range(5):
            w.write(np.full((51, 75, 3), k * 40, np.uint8))
        with pytest.raises(ValueError, match="uint8"):
            w.write(np.zeros((51, 75, 3), np.float32))
    meta, frames = read_video(tmp_path / "odd.mp4")
    assert meta["size"] == (76, 52) and len(frames) == 5


def test_cli_render_writes_a_video(tmp_path, capsys):
    out = tmp_path / "lap.mp4"
    rc = main(["render", "--track", "oval", "--driver", "reference", "--seed", "1", "--out", str(out),
               "--max-steps", "40", "--size", "128", "--view", "chase", "--no-progress"])
    assert rc == 0
    assert "41 frames" in capsys.readouterr().out
    meta, frames = read_video(out)
    assert len(frames) == 41 and meta["size"] == (128, 128)
    rc = main(["render", "--driver", "random", "--env", "drivesim/RandomTrack-v0", "--out", str(tmp_path / "r.mp4"),
               "--max-steps", "10", "--size", "64", "--no-progress"])
    assert rc == 0


@pytest.mark.parametrize("args, message", [
    (["--track", "nope"], "unknown built-in track"),
    (["--out", "x.avi"], ".mp4"),
    (["--checkpoint", "/no/such/checkpoint.pt"], "no such file"),
    (["--env", "drivesim/RandomTrack-v0", "--track", "oval"], "RandomTrack"),
    (["--max-steps", "0"], "--max-steps"),
])
def test_cli_render_errors_are_clean(tmp_path, capsys, args, message):
    argv = ["render", "--no-progress"] + args
    if "--out" not in args:
        argv += ["--out", str(tmp_path / "x.mp4")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("drivesim render: error:") and message in err


def test_video_falls_back_to_mp4v_with_a_warning(tmp_path):
    with pytest.warns(RuntimeWarning, match="falling back to OpenCV mp4v"):
        with VideoWriter(tmp_path / "fb.mp4", fps=10, codec="no-such-encoder") as w:
            for k in range(4):
                w.write(np.full((32, 48, 3), 60 * k, np.uint8))
    assert w.codec == "mp4v"
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "fb.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 4
