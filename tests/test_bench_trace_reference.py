"""bench/trace_reference.py: the reference's pass step by step."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import trace_reference  # noqa: E402


def test_the_reference_is_traced_past_the_overtake_scenarios_car_to_the_end_of_its_lap():
    lines = trace_reference.trace("traffic-overtake-oval", {}, seed=0, every=25)
    assert lines[-1].startswith("end at step") and "laps 1" in lines[-1], lines[-1]
    planned = [line for line in lines if "passing=0" in line]  # it passes the scenario's one car
    assert planned and all("m/s" in line for line in planned)


def test_a_scenario_without_traffic_is_refused_by_name():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "trace_reference.py"), "lap-oval"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "lap-oval: no traffic" in done.stderr
