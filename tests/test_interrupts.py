"""issue 9: interrupting (SIGINT, SIGTERM) or crashing any command that writes files leaves
every file that existed before byte-identical or replaced by a complete, valid one.

SIGINT, SIGTERM and an exception ("crash") are raised in-process at a set point of each
command (its N-th env step), which makes them deterministic and fast; a hard crash
(SIGKILL) is a real kill of a subprocess once the command is under way."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import cv2
import gymnasium as gym
import pytest

import agents
import drivesim.batched
import drivesim.env
from drivesim_cli import main

TINY = ["--no-progress", "--no-tensorboard", "--set", "n_steps=16", "--set", "batch_size=32", "--set", "n_epochs=1",
        "--set", "num_envs=2"]
SUITE = 'name = "tiny"\nscenarios = ["lap.toml"]\nbaseline = "baseline.json"\n'
SCENARIO = 'description = "a short drive"\nseeds = [0, 1, 2]\nmax_steps = 1500\n[env]\ntrack = "oval"\n[criteria]\nmin_progress = 10.0\n'


# -- what "complete and valid" means for each kind of file -------------------------------------

def valid(path: Path, old: bytes) -> bool:
    data = path.read_bytes()
    if data == old:
        return True
    suffix = path.suffix
    if suffix == ".pt":
        agents.load_checkpoint(path)
        return True
    if suffix == ".csv":  # an append-only log: the old rows, then whole new rows
        text = data.decode()
        rows = list(csv.reader(io.StringIO(text)))
        return (data.startswith(old) or not old) and text.endswith("\n") and len({len(r) for r in rows}) == 1
    if suffix == ".toml":
        tomllib.loads(data.decode())
        return True
    if suffix == ".json":
        json.loads(data)
        return True
    if suffix == ".mp4":
        video = cv2.VideoCapture(str(path))
        return video.isOpened() and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) > 0
    return False


def snapshot(root: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file() and "tb" not in p.parts}


def assert_kept(before: dict[Path, bytes]) -> None:
    for path, old in before.items():
        assert path.exists(), f"{path} was deleted"
        assert valid(path, old), f"{path} was changed into something incomplete"


# -- the commands, each over files that exist before -----------------------------------------

def _train(tmp: Path, out: Path) -> None:
    assert main(["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "128", "--out", str(out), *TINY]) == 0


def setup_train(tmp: Path):
    _train(tmp, tmp / "earlier")  # a finished run beside the new one
    (tmp / "notes.txt").write_text("mine")
    return ["train", "--env", "CartPole-v1", "--algo", "ppo", "--steps", "100000", "--out", str(tmp / "new"), *TINY]


def setup_resume(tmp: Path):
    _train(tmp, tmp / "run")
    return ["resume", "--out", str(tmp / "run"), "--steps", "100000", "--no-progress", "--no-tensorboard"]


def setup_render(tmp: Path):
    assert main(["render", "--out", str(tmp / "lap.mp4"), "--max-steps", "5", "--no-progress"]) == 0
    return ["render", "--out", str(tmp / "lap.mp4"), "--max-steps", "5000", "--no-progress"]


def setup_regress(tmp: Path):
    (tmp / "lap.toml").write_text(SCENARIO)
    (tmp / "suite.toml").write_text(SUITE)
    argv = ["regress", "--suite", str(tmp / "suite.toml"), "--workers", "1", "-q", "--json", str(tmp / "report.json")]
    assert main([*argv, "--update-baseline"]) == 0
    return [*argv, "--update-baseline"]


def setup_quickstart(tmp: Path):
    """A previous quickstart's outputs (made quickly: a tiny run, a short video, a report)."""
    qs = tmp / "qs"
    _train(tmp, qs / "run")
    (qs / "run" / "best.pt").write_bytes((qs / "run" / "checkpoint.pt").read_bytes())
    assert main(["render", "--out", str(qs / "lap.mp4"), "--max-steps", "5", "--no-progress"]) == 0
    (qs / "evaluation.json").write_text('{"steps": 128}')
    return ["quickstart", "--out", str(qs), "--steps", "1000000", "--heldout", "1", "--eval-every", "64", "--no-video"]


COMMANDS = {"train": setup_train, "resume": setup_resume, "render": setup_render, "regress": setup_regress,
            "quickstart": setup_quickstart}
# the method whose N-th call is where the command is interrupted: mid-training, mid-video, mid-suite
HOOKS = {"train": (gym.vector.SyncVectorEnv, "step", 20), "resume": (gym.vector.SyncVectorEnv, "step", 20),
         "render": (drivesim.env.DriveEnv, "step", 30), "regress": (drivesim.env.DriveEnv, "step", 300),
         "quickstart": (drivesim.batched.DriveVectorEnv, "step", 40)}  # the driving preset's batched env


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "crash"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_an_interrupted_or_crashing_command_keeps_every_file(tmp_path, monkeypatch, capsys, command, how):
    argv = COMMANDS[command](tmp_path)
    before = snapshot(tmp_path)
    cls, name, n = HOOKS[command]
    real = getattr(cls, name)
    calls = []

    def hooked(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == n:
            if how == "crash":
                raise RuntimeError("a crash in the middle of the work")
            signal.raise_signal(getattr(signal, how))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cls, name, hooked)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if how == "crash":  # raised out of the command, or (regress) reported as that run's ERROR
            try:
                code = main(argv)
            except RuntimeError as err:
                assert "a crash" in str(err)
            else:
                assert command == "regress" and code == 1
        else:
            assert main(argv) == (130 if how == "SIGINT" else 143)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(calls) >= n, "the command finished before the interruption point"
    assert_kept(before)
    leftovers = [p for p in tmp_path.rglob(".*") if p.is_file() or p.name.startswith(".quickstart")]
    assert not leftovers, leftovers  # no temporary file or staging folder is left behind
    if command in ("train", "resume") and how != "crash":  # an interrupted run saved its checkpoint to resume
        run = tmp_path / ("new" if command == "train" else "run")
        assert agents.load_checkpoint(run / "checkpoint.pt")["counters"]["steps"] > 0


# -- SIGKILL: no handler runs at all -----------------------------------------------------------

def _under_way(command: str, tmp: Path, stderr: list[str]) -> bool:
    if command == "train":
        return (tmp / "new" / "metrics.csv").exists() and len((tmp / "new" / "metrics.csv").read_text().splitlines()) > 2
    if command == "resume":
        return (tmp / "run" / "episodes.csv").stat().st_mtime > tmp_marks[tmp]
    if command == "render":
        return any(p.stat().st_size > 0 for p in tmp.glob(".lap.*.tmp.mp4"))
    if command == "regress":
        return any(line.startswith("[1/") for line in stderr)
    return any((p / "run" / "episodes.csv").exists() for p in (tmp / "qs").glob(".quickstart-*"))


tmp_marks: dict[Path, float] = {}


def test_a_killed_command_keeps_every_file(tmp_path_factory):
    """All five commands at once, each killed (SIGKILL) once under way."""
    procs = {}
    for command, setup in COMMANDS.items():
        tmp = tmp_path_factory.mktemp(f"kill-{command}")
        argv = [a for a in setup(tmp) if a != "-q"]  # regress: its progress lines say it is under way
        tmp_marks[tmp] = time.time()
        time.sleep(0.01)
        proc = subprocess.Popen([sys.executable, "-m", "drivesim_cli", *argv], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, cwd=tmp)
        lines: list[str] = []
        threading.Thread(target=lambda p=proc, out=lines: out.extend(p.stderr), daemon=True).start()
        procs[command] = (proc, tmp, snapshot(tmp), lines)
    deadline = time.monotonic() + 240
    pending = dict(procs)
    while pending and time.monotonic() < deadline:
        for command, (proc, tmp, _, lines) in list(pending.items()):
            if _under_way(command, tmp, lines):
                proc.kill()
                proc.wait()
                del pending[command]
            elif proc.poll() is not None:
                pytest.fail(f"{command} ended (status {proc.returncode}) before it was killed: {''.join(lines)[-2000:]}")
        time.sleep(0.05)
    for proc, *_ in pending.values():
        proc.kill()
    assert not pending, f"never under way: {sorted(pending)}"
    for command, (proc, tmp, before, _) in procs.items():
        assert proc.returncode == -signal.SIGKILL
        assert_kept(before)
