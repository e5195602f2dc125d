"""Parameter sharing: the hybrid agent trains one policy on every car of drivesim/MultiCar-v0
(the cars of one world as a Gymnasium vector env), and the return improves."""

import numpy as np
import pytest

import agents
from agents.rollout import VectorEnvCollector
from drivesim.multi_vector import MultiCarVectorEnv

pytestmark = pytest.mark.slow

CARS = 4
SETTINGS = {"track": "oval", "max_steps": 100}
CONFIG = {"num_envs": CARS, "vectorization": "auto", "n_steps": 64, "batch_size": 128, "n_epochs": 4,
          "lr": 3e-4, "log_std_init": -1.0, "gamma": 0.99,
          "normalize_reward": False, "lr_schedule": "linear", "kl_lr_target": 0.0}  # as the driving presets (and the defaults this test was written with)


def test_every_car_feeds_one_learner():
    collector = VectorEnvCollector("drivesim/MultiCar-v0", SETTINGS, CARS, seed=0, vectorization="auto")
    assert isinstance(collector.envs, MultiCarVectorEnv) and collector.envs.cars.num_cars == CARS

    def act(obs, episode_start):
        actions = np.tile([0.0, 0.5], (len(obs), 1)).astype(np.float32)
        return actions, actions, {}

    rollout = collector.collect(act, 120)
    assert rollout.obs.shape == (120, CARS, 19)
    assert sorted({e.env_index for e in rollout.episodes}) == list(range(CARS))  # every car's episodes


def test_shared_policy_return_improves(tmp_path):
    result = agents.train("drivesim/MultiCar-v0", "hybrid", seed=0, steps=8192, config=CONFIG, env_kwargs=SETTINGS,
                          out_dir=tmp_path, progress=False, tensorboard=False)
    returns = np.array(result.episode_returns)
    quarter = len(returns) // 4
    assert quarter >= 10
    first, last = returns[:quarter].mean(), returns[-quarter:].mean()
    assert last > first + 0.5, (first, last)
