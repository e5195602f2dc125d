"""The driving presets collect through drivesim's batched env (vectorization = "auto"): a
seeded run is bitwise the run that Gymnasium's SyncVectorEnv of lone envs gives."""

import numpy as np
import torch

import agents
from agents.rollout import VectorEnvCollector
from drivesim.batched import RandomTrackVectorEnv


def test_the_driving_preset_takes_the_batched_env():
    collector = VectorEnvCollector("drivesim/RandomTrack-v0", None, 4, seed=0, vectorization="auto")
    assert isinstance(collector.envs, RandomTrackVectorEnv)
    collector.close()


def test_a_seeded_run_is_the_same_with_the_batched_and_the_sync_vector_env(tmp_path):
    runs = {}
    for kind in ("sync", "auto"):
        result = agents.train("drivesim/RandomTrack-v0", "hybrid", seed=3, steps=2048, out_dir=tmp_path / kind,
                              overrides={"vectorization": kind, "n_epochs": 2}, env_kwargs={"max_steps": 60},
                              progress=False, tensorboard=False)
        weights = torch.load(result.checkpoint, weights_only=True)
        runs[kind] = (result.episode_returns, result.episode_lengths, weights)
    (ret_s, len_s, w_s), (ret_a, len_a, w_a) = runs["sync"], runs["auto"]
    assert len(ret_s) > 8 and ret_s == ret_a and len_s == len_a
    flat = lambda w: {k: v for k, v in _leaves(w)}  # noqa: E731
    ws, wa = flat(w_s), flat(w_a)
    assert any(isinstance(v, torch.Tensor) for v in ws.values())
    assert ws.keys() == wa.keys() and all(torch.equal(ws[k], wa[k]) for k in ws if isinstance(ws[k], torch.Tensor))


def _leaves(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{prefix}/{k}")
    elif isinstance(obj, (list, tuple)):
        for k, v in enumerate(obj):
            yield from _leaves(v, f"{prefix}/{k}")
    elif isinstance(obj, (torch.Tensor, np.ndarray, int, float)):
        yield prefix, obj
