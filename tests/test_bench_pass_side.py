"""bench/pass_side.py: the side of a car the reference driver passes, from starts across the road."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import pass_side  # noqa: E402


def test_the_side_follows_the_start_with_near_and_is_left_with_left():
    assert pass_side.side_passed("traffic-stopped-bend", "near", -0.6, car_s=60.0) == "R"
    assert pass_side.side_passed("traffic-stopped-bend", "near", 0.6, car_s=60.0) == "L"
    assert pass_side.side_passed("traffic-stopped-bend", "left", -0.6, car_s=60.0) == "L"


def test_bad_arguments_are_refused_by_name():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "pass_side.py"), "--offsets", "1"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--offsets must be at least 2" in done.stderr
