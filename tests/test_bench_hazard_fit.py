"""bench/hazard_fit.py: a checkpoint's error against the reference driver's labels, hazard states apart."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import hazard_fit  # noqa: E402
from agents import load_policy  # noqa: E402
from drivesim_cli.checkpoints import resolve_checkpoint  # noqa: E402


def test_the_shipped_driver_among_cars_is_split_into_hazard_and_plain_states_the_same_on_every_run():
    readings = load_policy(resolve_checkpoint("pretrained")).env_kwargs
    world = {**readings, "max_steps": 250, "randomize": {"traffic": [4, 4], "traffic_speed": [6, 8]}}
    first = hazard_fit.hazard_fit("pretrained", world, {}, episodes=1, first_seed=0)
    assert first["hazard"]["steps"] > 0 and first["plain"]["steps"] > 0
    assert first["hazard"]["steps"] + first["plain"]["steps"] <= 250
    for kind in ("hazard", "plain"):
        assert first[kind]["steer_mse"] >= 0 and first[kind]["throttle_mse"] >= 0
    # a driver fitted to these labels steers, on its plain road, much as they do
    assert 0.5 < first["plain"]["steer_slope"] < 1.5
    assert hazard_fit.hazard_fit("pretrained", world, {}, episodes=1, first_seed=0) == first


def test_a_checkpoint_that_is_not_there_is_refused_by_name(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "hazard_fit.py"), "--checkpoint",
                           str(tmp_path / "nope.pt"), "--world", "{}"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "nope.pt" in done.stderr
