"""bench/hazard_share.py: the share of the reference driver's steps that a box or a car shapes."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import hazard_share  # noqa: E402


def test_an_empty_road_has_no_hazard_steps_and_traffic_and_boxes_give_some_the_same_on_every_run():
    empty = hazard_share.hazard_share({"max_steps": 300}, episodes=1, first_seed=0)
    assert empty == (300, 0)
    busy = {"max_steps": 300, "randomize": {"traffic": [4, 4], "traffic_speed": [6, 8], "obstacles": [3, 3]}}
    steps, hazard = hazard_share.hazard_share(busy, episodes=2, first_seed=0)
    assert steps > 0 and 0 < hazard < steps
    assert hazard_share.hazard_share(busy, episodes=2, first_seed=0) == (steps, hazard)


def test_a_world_that_is_not_json_is_refused_by_name():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "hazard_share.py"), "--world", "{traffic: 3"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--world: not a JSON table" in done.stderr
