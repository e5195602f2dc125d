"""scripts/train_robust_driver.sh, the shipped robust driver's recipe as one command, on a tiny
budget: five teachers (seeds 0-4), then the student of their mean action (seed 1)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "train_robust_driver.sh"


def run(out: Path, **env):
    env = {**os.environ, "DRIVESIM": str(Path(sys.executable).parent / "drivesim"), "JOBS": "2", **env}
    return subprocess.run(["bash", str(SCRIPT), str(out)], capture_output=True, text=True, env=env, timeout=600)


def test_the_recipe_distils_five_teachers_into_one_driver_and_keeps_a_used_directory(tmp_path):
    import agents

    done = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="2", TEACHER_ARGS="--imitate-box-side keep",
               DISTILL_ARGS="--set hidden_sizes=[32,32]")
    assert done.returncode == 0, done.stderr
    teachers = [tmp_path / "robust" / f"teacher-seed{s}" / "imitation.pt" for s in range(5)]
    assert [agents.load_checkpoint(t)["counters"]["seed"] for t in teachers] == [0, 1, 2, 3, 4]
    # TEACHER_ARGS shape the teachers' labels only: the distillation's labels are the teachers'
    assert all(agents.load_checkpoint(t)["collector"]["imitation_box_side"] == "keep" for t in teachers)
    driver = agents.load_checkpoint(tmp_path / "robust" / "driver" / "imitation.pt")
    assert "imitation_box_side" not in driver["collector"]
    # DISTILL_ARGS shape the driver's run only: its own network, the teachers' left as the recipe's
    assert driver["config"]["hidden_sizes"] == [32, 32]
    assert all(agents.load_checkpoint(t)["config"]["hidden_sizes"] == [256, 256] for t in teachers)
    assert driver["counters"]["seed"] == 1 and driver["counters"]["imitation_steps"] == 2048
    assert driver["collector"]["imitation_teacher"] == ",".join(map(str, teachers))
    assert driver["env_kwargs"]["track_generator"] == {"random": 3, "switchback": 1}
    assert "driver/imitation.pt in" in done.stderr

    again = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="2")
    assert again.returncode == 2 and "is not empty" in again.stderr


def test_a_failed_teacher_stops_the_recipe_before_the_distillation(tmp_path):
    done = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="0")
    assert done.returncode == 1
    assert "teacher-seed0 failed" in done.stderr and "--imitate-rounds > 0" in done.stderr
    assert "the distillation needs all five" in done.stderr and not (tmp_path / "robust" / "driver").exists()


def test_the_recipe_defaults_are_those_of_the_shipped_robust_driver():
    import json
    import re

    import agents
    from drivesim_cli.checkpoints import resolve_checkpoint

    text = SCRIPT.read_text()
    world = json.loads(re.search(r"export WORLD=\$\{WORLD:-'(.*)'\}", text).group(1))
    shipped = agents.load_checkpoint(resolve_checkpoint("pretrained-robust"))
    assert world == shipped["env_kwargs"]  # the script remakes the shipped file's world
    distill = re.search(r"DISTILL_ARGS=\$\{DISTILL_ARGS---set hidden_sizes=(\[[0-9, ]+\])\}", text).group(1)
    assert json.loads(distill) == shipped["config"]["hidden_sizes"] and shipped["counters"]["seed"] == 1
