"""bench/reference_labels.py: the reference with its label options, against the default."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import reference_labels  # noqa: E402


def test_every_variant_is_a_set_of_reference_driver_options_it_takes():
    import gymnasium as gym

    import drivesim

    env = gym.make("drivesim/Track-v0", track="oval")
    for name, kwargs in reference_labels.VARIANTS.items():
        drivesim.ReferenceDriver(env, **kwargs)  # raises on an option it does not know
    assert reference_labels.VARIANTS["default"] == {}


def test_an_unknown_variant_is_refused_by_name():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "reference_labels.py"), "--world", "{}",
                           "--variants", "both,nearest"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "'nearest'" in done.stderr
