"""The main job (`drivesim quickstart`) and held-out evaluation during training."""

import csv
import json

import cv2
import pytest

from drivesim_cli import main


def test_quickstart_runs_end_to_end_and_writes_every_file(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), "--steps", "4096", "--heldout", "2", "--eval-every", "2048"]) == 0
    printed = capsys.readouterr().out
    for name in ("run/best.pt", "run/checkpoint.pt", "learning_curve.png", "evaluation.md", "evaluation.json", "lap.mp4"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
        if name != "run/checkpoint.pt":  # the last checkpoint is written but best.pt is the one reported
            assert str(out / name) in printed, name
    with open(out / "run" / "heldout.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == [2048, 4096]
    assert all(0.0 <= float(r["completion"]) <= 1.0 for r in rows)
    report = json.loads((out / "evaluation.json").read_text())
    assert report["reference"]["completion"] == 1.0 and len(report["tracks"]) == 2
    png = cv2.imread(str(out / "learning_curve.png"))
    assert png is not None and png.shape[0] > 100 and png.shape[1] > 100
    video = cv2.VideoCapture(str(out / "lap.mp4"))
    assert video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) > 1


@pytest.mark.parametrize("argv, message", [
    (["--env", "CartPole-v1"], "not a drivesim env"),
    (["--steps", "0"], "--steps"),
    (["--heldout", "0"], "--heldout"),
])
def test_quickstart_rejects_bad_input(tmp_path, capsys, argv, message):
    assert main(["quickstart", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
