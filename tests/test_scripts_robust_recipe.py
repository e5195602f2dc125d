"""scripts/train_robust_driver.sh, the shipped robust driver's recipe as one command, on a tiny
budget: ten teachers (two sets of seeds 0-4, two worlds), then the student of their mean action (seed 1)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "train_robust_driver.sh"


def teacher_world() -> dict:
    """The script's default TEACHER_WORLD."""
    return json.loads(re.search(r"export TEACHER_WORLD=\$\{TEACHER_WORLD:-'(.*)'\}", SCRIPT.read_text()).group(1))


def run(out: Path, **env):
    env = {**os.environ, "DRIVESIM": str(Path(sys.executable).parent / "drivesim"), "JOBS": "2", **env}
    return subprocess.run(["bash", str(SCRIPT), str(out)], capture_output=True, text=True, env=env, timeout=600)


def test_the_recipe_distils_ten_teachers_of_two_worlds_into_one_driver_and_keeps_a_used_directory(tmp_path):
    import agents

    done = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="2", TEACHER_ARGS="--imitate-box-side keep",
               DISTILL_ARGS="--set hidden_sizes=[32,32]")
    assert done.returncode == 0, done.stderr
    first = [tmp_path / "robust" / f"teacher-seed{s}" / "imitation.pt" for s in range(5)]
    second = [tmp_path / "robust" / f"teacher2-seed{s}" / "imitation.pt" for s in range(5)]
    assert [agents.load_checkpoint(t)["counters"]["seed"] for t in first + second] == [0, 1, 2, 3, 4] * 2
    # TEACHER_ARGS shape the first five's labels only (here instead of the default LABELS), TEACHER2_ARGS the second five's
    assert all(agents.load_checkpoint(t)["collector"]["imitation_box_side"] == "keep" for t in first)
    assert not any("imitation_pace" in agents.load_checkpoint(t)["collector"] for t in first)
    assert all(agents.load_checkpoint(t)["collector"]["imitation_pace"] == [0.8, 0.6] for t in second)
    assert not any("imitation_box_side" in agents.load_checkpoint(t)["collector"] for t in second)
    # the first five and the driver train in TEACHER_WORLD (slalom boxes among its hazards), the second five in WORLD
    driver = agents.load_checkpoint(tmp_path / "robust" / "driver" / "imitation.pt")
    assert all(agents.load_checkpoint(t)["env_kwargs"] == driver["env_kwargs"] for t in first)
    assert driver["env_kwargs"]["randomize"]["obstacle_slalom"] == 0.3 and driver["env_kwargs"]["observe_pass_plan"]
    assert not any("obstacle_slalom" in agents.load_checkpoint(t)["env_kwargs"]["randomize"] for t in second)
    # both sets' labels are LABELS by default: the second five's memoryless, held-braking passes
    assert all(agents.load_checkpoint(t)["collector"]["imitation_pass_line"] == "memoryless" for t in second)
    assert all(agents.load_checkpoint(t)["collector"]["imitation_car_braking"] == "held" for t in second)
    assert not {"imitation_box_side", "imitation_pace"} & set(driver["collector"])
    # DISTILL_ARGS shape the driver's run only: its own network, the teachers' left as the recipe's
    assert driver["config"]["hidden_sizes"] == [32, 32]
    assert all(agents.load_checkpoint(t)["config"]["hidden_sizes"] == [256, 256] for t in first + second)
    assert driver["counters"]["seed"] == 1 and driver["counters"]["imitation_steps"] == 2048
    assert driver["collector"]["imitation_teacher"] == ",".join(map(str, first + second))
    assert "driver/imitation.pt in" in done.stderr
    assert '"observe_pass_plan": true' in done.stderr and '"num_rays": 64' in done.stderr  # how to judge it: WORLD's readings

    # TEACHER2_WORLD=none: the first set only (the recipe of the drivers shipped before); TEACHER_SEEDS: its seeds;
    # DISTILL_WORLD: the driver's own (here the teachers' readings in the mild randomised world)
    mild = {**teacher_world(), "randomize": "mild"}
    two = run(tmp_path / "two", IMITATE_STEPS="2048", IMITATE_ROUNDS="2", TEACHER2_WORLD="none", TEACHER_SEEDS="3 1",
              DISTILL_ARGS="--set hidden_sizes=[32,32]", DISTILL_WORLD=json.dumps(mild))
    assert two.returncode == 0, two.stderr
    assert sorted(p.name for p in (tmp_path / "two").iterdir() if p.is_dir()) == ["driver", "teacher-seed1", "teacher-seed3"]
    assert agents.load_checkpoint(tmp_path / "two" / "driver" / "imitation.pt")["collector"]["imitation_teacher"] == \
        ",".join(str(tmp_path / "two" / f"teacher-seed{s}" / "imitation.pt") for s in (3, 1))
    assert agents.load_checkpoint(tmp_path / "two" / "driver" / "imitation.pt")["env_kwargs"] == mild

    again = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="2")
    assert again.returncode == 2 and "is not empty" in again.stderr


def test_a_failed_teacher_stops_the_recipe_before_the_distillation(tmp_path):
    done = run(tmp_path / "robust", IMITATE_STEPS="2048", IMITATE_ROUNDS="0")
    assert done.returncode == 1
    assert "teacher-seed0 failed" in done.stderr and "--imitate-rounds > 0" in done.stderr
    assert "the distillation needs all of them" in done.stderr and not (tmp_path / "robust" / "driver").exists()


def test_the_recipe_defaults_are_those_of_the_shipped_robust_driver():
    import agents
    from drivesim_cli.checkpoints import resolve_checkpoint

    text = SCRIPT.read_text()
    world = teacher_world()
    assert "export DISTILL_WORLD=${DISTILL_WORLD:-$TEACHER_WORLD}" in text
    shipped = agents.load_checkpoint(resolve_checkpoint("pretrained"))
    assert world == shipped["env_kwargs"]  # the script remakes the shipped file's world, its distillation's
    distill = re.search(r"DISTILL_ARGS=\$\{DISTILL_ARGS---set hidden_sizes=(\[[0-9, ]+\])\}", text).group(1)
    assert json.loads(distill) == shipped["config"]["hidden_sizes"] and shipped["counters"]["seed"] == 1
