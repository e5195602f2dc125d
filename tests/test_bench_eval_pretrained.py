"""bench/eval_pretrained.py, which writes the shipped drivers' evaluation files: the checkpoint drives
with its own readings, and with --randomize the same tracks again in that world, by condition."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "drivesim_cli" / "pretrained"

pytestmark = pytest.mark.slow


def test_the_robust_driver_is_judged_in_its_readings_plain_and_randomised(tmp_path):
    cmd = [sys.executable, str(ROOT / "bench" / "eval_pretrained.py"), "--checkpoint",
           str(PRETRAINED / "hybrid-robust-driver.pt"), "--tracks", "1", "--randomize", "full", "--name", "x",
           "--out", str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evaluation-x.json", "evaluation-x.md"]
    md = (tmp_path / "evaluation-x.md").read_text()
    assert '## The same test tracks with `randomize="full"`' in md and "--randomize full --name x" in md
    assert "1,000,000 labelled steps of DAgger" in md  # how it was trained: by imitation, not RL
    data = json.loads((tmp_path / "evaluation-x.json").read_text())
    # it reads 64 rays, the object list and the pass plan: given them, it laps the plain test track
    assert data["agent"]["completion"] == 1.0 and data["agent"]["collisions"] == 0
    plain, randomized = data["tracks"][0], data["randomized"]["tracks"][0]
    assert plain["agent"]["track"] == randomized["agent"]["track"] == "random:2000000"
    assert randomized["agent"]["conditions"] == randomized["reference"]["conditions"]  # the same draws for both
    assert randomized["agent"]["conditions"] != plain["agent"]["conditions"]
