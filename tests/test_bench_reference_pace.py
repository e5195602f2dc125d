"""bench/reference_pace.py: the reference driver at a faster pace against the usual one."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import reference_pace  # noqa: E402


def test_a_larger_share_of_grip_laps_a_held_out_track_faster_and_the_usual_pace_is_the_yardstick():
    got = reference_pace.on_tracks(0.8, 0.6, ["random:1000001"], workers=1)
    for world in ("plain", "full"):
        assert got[world]["tracks"] == 1 and got[world]["usual clean laps"] == 1, got
    assert got["plain"]["clean laps"] == 1 and got["plain"]["lap time / usual"] < 0.99, got
    same = reference_pace.on_tracks(*reference_pace.USUAL_PACE, ["random:1000001"], workers=1)
    assert same["plain"]["lap time / usual"] == 1.0 and same["full"]["lap time / usual"] == 1.0


def test_a_pace_outside_the_grip_budget_is_refused():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "reference_pace.py"), "--pace", "0.8,1.2"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "two shares of the grip budget in (0, 1]" in done.stderr
