"""The main job (`drivesim quickstart`) and held-out evaluation during training."""

import csv
import json

import cv2
import pytest

import drivesim
from drivesim.evaluation import TEST_SEED_START, heldout_tracks, lap_trials
from drivesim_cli import main
from cli_run import run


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
    # plain and randomised test tracks, each broken down by condition
    text = (out / "evaluation.md").read_text()
    assert text.count("By condition") == 2 and 'randomize="full"' in text
    randomized = report["randomized"]
    assert randomized["randomize"] == "full" and len(randomized["tracks"]) == 2
    assert sum(r["episodes"] for r in randomized["breakdown"] if r["condition"] == "friction") == 2
    assert randomized["tracks"][0]["agent"]["conditions"] == randomized["tracks"][0]["reference"]["conditions"]
    png = cv2.imread(str(out / "learning_curve.png"))
    assert png is not None and png.shape[0] > 100 and png.shape[1] > 100
    video = cv2.VideoCapture(str(out / "lap.mp4"))
    assert video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) > 1


@pytest.mark.parametrize("argv, message", [
    (["--env", "CartPole-v1"], "not a drivesim env"),
    (["--steps", "0"], "--steps"),
    (["--heldout", "0"], "--heldout"),
    (["--heldout-randomize", "wet"], "--heldout-randomize: drivesim: randomize='wet'"),
])
def test_quickstart_rejects_bad_input(tmp_path, capsys, argv, message):
    assert main(["quickstart", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing left behind, not even the staging folder


def test_eval_on_held_out_test_tracks_breaks_results_down_by_condition(tmp_path, capsys):
    path = tmp_path / "e.json"
    assert main(["eval", "--checkpoint", "pretrained", "--episodes", "2", "--env", "drivesim/RandomTrack-v0",
                 "--env-kwargs", '{"randomize": "full", "max_steps": 200}', "--track-set", "test", "--json", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "by condition" in printed and "| tyre grip (x dry asphalt) |" in printed
    report = json.loads(path.read_text())
    episodes = report["per_episode"]
    assert [e["track"] for e in episodes] == ["random:2000000", "random:2000001"] and report["seed"] == 0
    assert all(e["seed"] == 0 for e in episodes)
    # the same draws as any driver's lap trials on those tracks (the quickstart's, bench/'s)
    trials = lap_trials(lambda env: drivesim.ReferenceDriver(env), heldout_tracks(2, TEST_SEED_START),
                        randomize="full", max_steps=5)
    assert [e["conditions"] for e in episodes] == [t.conditions for t in trials]
    assert sum(r["episodes"] for r in report["breakdown"] if r["condition"] == "traffic") == 2

    assert main(["eval", "--checkpoint", "pretrained", "--episodes", "1", "--track-set", "validation",
                 "--env-kwargs", '{"max_steps": 20}', "--json", str(path)]) == 0
    assert json.loads(path.read_text())["per_episode"][0]["track"] == "random:1000000"


@pytest.mark.parametrize("argv, message", [
    (["--track-set", "training"], "invalid choice: 'training'"),
    (["--track-set", "test", "--track", "oval"], "not allowed with argument"),
])
def test_eval_rejects_bad_track_sets(capsys, argv, message):
    code, _, err = run(capsys, "eval", "--checkpoint", "pretrained", "--episodes", "1", *argv)
    assert code == 2 and message in err


def test_train_on_a_scenario_by_name_keeps_its_settings(tmp_path, capsys):
    import agents

    out = tmp_path / "slalom"
    rc = main(["train", "--env", "scenario:slalom", "--algo", "hybrid", "--steps", "1024", "--out", str(out),
               "--no-progress", "--no-tensorboard", "--env-kwargs", '{"friction": 0.8}'])
    assert rc == 0
    policy = agents.load_policy(out / "checkpoint.pt")
    assert policy.env_id.endswith("drivesim/Track-v0")
    assert policy.env_kwargs["track"] == "oval" and len(policy.env_kwargs["obstacles"]) == 6
    assert policy.env_kwargs["friction"] == 0.8  # --env-kwargs on top of the scenario's settings

    assert main(["eval", "--checkpoint", str(out), "--episodes", "1", "--env", "scenario:lap-oval",
                 "--json", str(tmp_path / "e.json")]) == 0
    report = json.loads((tmp_path / "e.json").read_text())
    assert report["per_episode"][0]["track"] == "oval" and "laps" in report["per_episode"][0]

    assert main(["train", "--env", "scenario:no-such-scenario", "--algo", "hybrid", "--steps", "1024",
                 "--out", str(tmp_path / "x")]) == 2
    assert "no-such-scenario" in capsys.readouterr().err


def test_train_heldout_keeps_the_best_checkpoint(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--env", "drivesim/RandomTrack-v0", "--algo", "hybrid", "--steps", "2048", "--out", str(out),
                 "--heldout", "1", "--eval-every", "1024", "--no-progress", "--no-tensorboard"]) == 0
    with open(out / "heldout.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == [1024, 2048] and rows[0]["best"] == "1"
    assert (out / "best.pt").is_file()
    assert main(["train", "--env", "CartPole-v1", "--algo", "hybrid", "--steps", "1024", "--out", str(tmp_path / "cp"),
                 "--heldout", "2"]) == 2


def _train_heldout(out, *extra):
    from cli_run import TINY

    return ["train", "--env", "drivesim/RandomTrack-v0", "--algo", "ppo", "--steps", "128", "--out", str(out), *TINY,
            "--heldout", "1", "--eval-every", "64", "--env-kwargs", '{"max_steps": 120}', *extra]


def _red_pixels(png):
    image = cv2.imread(str(png))  # BGR; the randomised curve is matplotlib's tab:red (214, 39, 40)
    return int(((abs(image[:, :, 2].astype(int) - 214) < 12) & (image[:, :, 1] < 70) & (image[:, :, 0] < 70)).sum())


def test_train_heldout_randomize_logs_the_plain_and_the_randomised_set(tmp_path, capsys):
    from drivesim.plots import plot_learning_curve

    from drivesim_cli.driving import HELDOUT_FIELDS, RANDOMIZED_FIELDS

    plain, both = tmp_path / "plain", tmp_path / "both"
    assert main(_train_heldout(plain)) == 0
    assert main(_train_heldout(both, "--heldout-randomize", "full")) == 0
    assert "with randomize='full'" in capsys.readouterr().err
    read = lambda run: list(csv.DictReader(open(run / "heldout.csv")))  # noqa: E731
    assert list(read(plain)[0]) == list(HELDOUT_FIELDS)  # off: today's columns, nothing more
    rows = read(both)
    assert list(rows[0]) == list(RANDOMIZED_FIELDS) and [int(r["step"]) for r in rows] == [64, 128]
    for r in rows:
        assert float(r["score"]) == min(float(r["completion"]), float(r["randomized_completion"]))
        assert 0 <= float(r["randomized_mean_lap_progress"]) <= 1
    # the plain columns are the plain run's: the same seed, the same policy, the same tracks
    assert [r["completion"] for r in rows] == [r["completion"] for r in read(plain)]
    assert [r["mean_return"] for r in rows] == [r["mean_return"] for r in read(plain)]
    assert rows[0]["best"] == "1" and (both / "best.pt").is_file()
    # the learning curve draws the randomised set as a second (red) line only when it was logged
    assert _red_pixels(plot_learning_curve(both, tmp_path / "both.png")) > 50
    assert _red_pixels(plot_learning_curve(plain, tmp_path / "plain.png")) == 0

    # resuming goes on with the same held-out sets, and refuses to mix the two kinds of log
    code, _, err = run(capsys, "resume", "--out", str(both), "--steps", "64", "--no-progress", "--no-tensorboard",
                       "--heldout", "1", "--eval-every", "64")
    assert code == 2 and "resume it with --heldout-randomize" in err
    code, _, err = run(capsys, "resume", "--out", str(both), "--steps", "64", "--no-progress", "--no-tensorboard",
                       "--heldout", "1", "--eval-every", "64", "--heldout-randomize", "full")
    assert code == 0, err
    assert [int(r["step"]) for r in read(both)] == [64, 128, 192] and list(read(both)[0]) == list(RANDOMIZED_FIELDS)


@pytest.mark.parametrize("extra, message", [
    (["--heldout-randomize", "wet"], "randomize='wet': must be one of"),
    (["--heldout-randomize", '{"friction": [1.0, 0.5]}'], "randomize.friction=[1.0, 0.5]: low must be <= high"),
    (["--heldout-randomize", "{friction"], "not a preset name nor a valid JSON table"),
    (["--heldout-randomize", "full", "--env-kwargs", '{"friction": 0.8}'], "friction"),
])
def test_train_heldout_randomize_rejects_bad_values(tmp_path, capsys, extra, message):
    code, _, err = run(capsys, *_train_heldout(tmp_path / "run", *extra))
    assert code == 2 and message in err and "--heldout-randomize" in err
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_heldout_randomize_needs_heldout(tmp_path, capsys):
    code, _, err = run(capsys, "train", "--env", "drivesim/RandomTrack-v0", "--algo", "ppo", "--steps", "64",
                       "--out", str(tmp_path / "r"), "--heldout-randomize", "full")
    assert code == 2 and "needs --heldout N" in err


def test_heldout_best_follows_the_worse_of_the_plain_and_the_randomised_set(tmp_path):
    from types import SimpleNamespace

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from drivesim.evaluation import LapTrial
    from drivesim_cli.driving import HeldoutEvaluator

    # completions per check: plain rises while the randomised set falls at the third check
    plan = {"plain": [0.5, 0.5, 1.0, 1.0], "randomized": [0.0, 0.5, 0.0, 1.0]}
    calls = []

    def run_trials(policy, tracks, env_id, settings):
        world = "randomized" if "randomize" in settings else "plain"
        calls.append((world, settings))
        done = plan[world][sum(w == world for w, _ in calls) - 1]
        return [LapTrial(t, 0, i < done * len(tracks), 40.0, 0, 1.0, 10.0, 100) for i, t in enumerate(tracks)]

    saved = []
    evaluator = HeldoutEvaluator(tmp_path, ["random:1000000", "random:1000001"], {"randomize": "mild", "max_steps": 50},
                                 run_trials=run_trials, randomize="full")
    for step in (100, 200, 300, 400):
        evaluator(SimpleNamespace(steps=step, train_seconds=1.0, policy=lambda: None,
                                  save_checkpoint=lambda path, step=step: saved.append(step)))
    evaluator.close()
    # the plain set drops the run's own randomize, the randomised one replaces it; other settings stay
    assert calls[0] == ("plain", {"max_steps": 50}) and calls[1] == ("randomized", {"max_steps": 50, "randomize": "full"})
    rows = list(csv.DictReader(open(tmp_path / "heldout.csv")))
    assert [float(r["score"]) for r in rows] == [0.0, 0.5, 0.0, 1.0]
    assert [r["best"] for r in rows] == ["1", "1", "0", "1"] and saved == [100, 200, 400]
    scalars = EventAccumulator(str(tmp_path / "tb")).Reload()
    assert [e.value for e in scalars.Scalars("heldout/randomized_completion")] == plan["randomized"]
    assert [e.value for e in scalars.Scalars("heldout/completion")] == plan["plain"]
