"""bench/label_saturation.py: how often labels and actions sit at the action space's bounds."""

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import label_saturation  # noqa: E402


def test_shares_count_the_steps_at_each_bound():
    actions = np.array([[1.0, 1.0], [-1.0, 0.995], [0.2, -1.0], [0.0, 0.5]], np.float32)
    assert label_saturation.shares(actions) == {"steer at a bound": 0.5, "throttle at +1": 0.25,
                                                "throttle >= 0.99": 0.5, "throttle at -1": 0.25}


def test_a_lap_of_the_reference_driver_is_full_throttle_for_much_of_it_and_the_table_says_so():
    # the reference driver labels the lap of a driver and of a teacher mean alike, step for step
    got = label_saturation.measure("pretrained", "pretrained,pretrained", 1)
    assert got["reference labels"]["steps"] == got["student actions"]["steps"] == got["teacher-mean labels"]["steps"] > 300
    assert got["reference labels"]["throttle at +1"] > 0.2  # it accelerates flat out out of every bend
    # the mean of two copies of the driver is the driver
    assert got["teacher-mean labels"]["throttle >= 0.99"] == got["student actions"]["throttle >= 0.99"]
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "label_saturation.py"), "--checkpoint", "pretrained",
                           "--tracks", "0"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--tracks must be at least 1" in done.stderr
