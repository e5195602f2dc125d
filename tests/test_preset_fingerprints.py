"""Every shipped preset trains exactly as it did when its fingerprint was recorded.

A preset run's fingerprint is a SHA-256 over the agent's full state (network weights,
optimiser moments, normalisation statistics) and the episode returns after a short seeded
training run. The recorded values live in tests/data/preset_fingerprints.json; they change
only when a preset's behaviour is meant to change (rerun this file as a script to record
them, and say why in the commit). Changing a *default* must never change them: a preset
pins every key it relies on (see agents/config.py, "Defaults").

    python tests/test_preset_fingerprints.py      # record the fingerprints of the current code
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivesim_cli.portable import pin  # noqa: E402

pin()  # before torch loads, as tests/conftest.py does for the test session
import agents  # noqa: E402
import torch  # noqa: E402
from agents.config import ONLINE_ALGORITHMS, PRESET_DIR, resolve_config  # noqa: E402

RECORD = Path(__file__).parent / "data" / "preset_fingerprints.json"
ROLLOUTS = 2  # collect/learn cycles per batched preset run (online presets: ONLINE_STEPS steps)
ONLINE_STEPS = 300
ENV_IDS = {"CartPole-v1": "CartPole-v1", "MountainCarContinuous-v0": "MountainCarContinuous-v0",
           "drivesim-Track-v0": "drivesim/Track-v0", "drivesim-RandomTrack-v0": "drivesim/RandomTrack-v0",
           "drivesim-MultiCar-v0": "drivesim/MultiCar-v0"}


def preset_runs() -> list[tuple[str, str, str]]:
    """(preset file name, algo, env id) of every shipped preset."""
    out = []
    for path in sorted(PRESET_DIR.glob("*.toml")):
        algo = next(a for a in sorted(agents.ALGORITHMS, key=len, reverse=True) if path.stem.startswith(a + "-"))
        out.append((path.name, algo, ENV_IDS[path.stem[len(algo) + 1:]]))
    return out


def _digest(h, value) -> None:
    if isinstance(value, dict):
        for key in sorted(value, key=str):
            h.update(str(key).encode())
            _digest(h, value[key])
    elif isinstance(value, (list, tuple)):
        for item in value:
            _digest(h, item)
    elif isinstance(value, torch.Tensor):
        h.update(value.detach().cpu().contiguous().numpy().tobytes())
    elif isinstance(value, np.ndarray):
        h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(repr(value).encode())


def fingerprint(name: str, algo: str, env_id: str) -> str:
    """Train the preset (as `drivesim train` resolves it: no config file, no overrides), seed 0."""
    if env_id.startswith("drivesim"):
        import drivesim  # noqa: F401  (registers the envs)
    cfg, source = resolve_config(algo, env_id)
    assert source == f"preset {name}", source
    steps = ONLINE_STEPS if algo in ONLINE_ALGORITHMS else ROLLOUTS * cfg.n_steps * cfg.num_envs
    captured = {}
    result = agents.train(env_id, algo, seed=0, steps=steps, progress=False, tensorboard=False,
                          callback=lambda s: captured.__setitem__("state", s.agent.state_dict()), callback_every=10**12)
    h = hashlib.sha256()
    _digest(h, captured["state"])
    _digest(h, [float(r) for r in result.episode_returns])
    return h.hexdigest()


@pytest.mark.parametrize("name,algo,env_id", preset_runs())
def test_preset_run_is_bit_identical_to_its_record(name, algo, env_id):
    recorded = json.loads(RECORD.read_text())
    assert name in recorded, f"no recorded fingerprint for preset {name}: record it (python {__file__})"
    assert fingerprint(name, algo, env_id) == recorded[name], f"preset {name} no longer trains as recorded"


if __name__ == "__main__":
    torch.set_num_threads(1)
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    RECORD.write_text(json.dumps({n: fingerprint(n, a, e) for n, a, e in preset_runs()}, indent=1) + "\n")
    print(RECORD.read_text())
