"""bench/label_fit.py: the reference's labels fitted offline, held-out error by kind of state."""

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import label_fit  # noqa: E402
from agents import load_policy  # noqa: E402
from drivesim_cli.checkpoints import resolve_checkpoint  # noqa: E402


def _world():
    readings = load_policy(resolve_checkpoint("pretrained")).env_kwargs
    return {**readings, "max_steps": 200, "randomize": {"traffic": [4, 4], "traffic_speed": [6, 8]}}


def test_states_among_slow_cars_are_labelled_with_the_pass_and_its_side_the_same_on_every_run():
    data = label_fit.collect("pretrained", _world(), {"pass_side": "left"}, episodes=5, first_seed=0,
                             expert_share=0.5)
    kinds = set(data["kind"])
    assert "passing" in kinds and "plain" in kinds, kinds
    passing = data["kind"] == "passing"
    assert set(np.abs(data["side"][passing])) == {1.0} and not data["side"][~passing].any()
    assert data["car_listed"][passing].mean() > 0.5  # the car passed is mostly in sight
    assert np.all(np.isin(data["seed"], np.arange(5))) and len(data["obs"]) == len(data["label"]) <= 5 * 200
    result = label_fit.fit(data, "side", (32, 32), epochs=2)
    assert result["hazard"]["states"] == sum(result[k]["states"] for k in ("passing", "box", "other hazard"))
    assert result["plain"]["states"] > 0 and result["plain"]["steer_mse"] >= 0.0
    again = label_fit.collect("pretrained", _world(), {"pass_side": "left"}, episodes=5, first_seed=0,
                              expert_share=0.5)
    assert np.array_equal(again["label"], data["label"]) and label_fit.fit(again, "side", (32, 32), epochs=2) == result


def test_an_unknown_planning_variable_is_refused_by_name():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "label_fit.py"), "--world", "{}",
                           "--privileged", "none,speed"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "'speed'" in done.stderr
