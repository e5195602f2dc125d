"""The cars of one :class:`drivesim.multi.MultiCarEnv` as a Gymnasium vector env: one sub-env a
car, so that one learner trains one shared policy on every car's experience (parameter
sharing) through the ordinary vector-env interface::

    envs = gymnasium.make_vec("drivesim/MultiCar-v0", num_envs=4, vectorization_mode="vector_entry_point",
                              track="oval")
    obs, infos = envs.reset(seed=0)                     # (4, obs_dim): car_0 .. car_3
    obs, rewards, terminations, truncations, infos = envs.step(actions)   # actions (4, 2)

Same-step autoreset (``metadata["autoreset_mode"]``): when a car's episode ends, the
observation returned for it is already that of its next episode (the car put back on the
freest stretch of the track by :meth:`MultiCarEnv.respawn`, while the other cars drive on),
and ``infos["final_obs"][i]`` / ``infos["final_info"]`` hold the episode's last ones, as
``gymnasium.vector.SyncVectorEnv`` does in that mode. ``reset`` starts every car again on
the start grid. ``gymnasium.make("drivesim/MultiCar-v0")`` (no vector) gives one car alone:
``drivesim/Track-v0`` with the same settings and spaces, e.g. to evaluate the shared policy.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .multi import MultiCarEnv

__all__ = ["MultiCarVectorEnv"]


class MultiCarVectorEnv(VectorEnv):
    """``num_envs`` cars on one track (keyword arguments: ``drivesim/Track-v0``'s), one sub-env each."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 2, **env_kwargs: Any):
        self.cars = MultiCarEnv(num_cars=num_envs, **env_kwargs)
        self.num_envs = self.cars.num_cars
        self.agents = list(self.cars.possible_agents)
        self.single_observation_space = self.cars.observation_space(self.agents[0])
        self.single_action_space = self.cars.action_space(self.agents[0])
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**type(self).metadata, "render_fps": self.cars.metadata["render_fps"]}
        self.render_mode = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"drivesim/MultiCar-v0: the cars share one world and one seed, got seed={seed!r}")
        super().reset(seed=seed)
        obs, infos = self.cars.reset(seed=None if seed is None else int(seed), options=options)
        vector_infos: dict[str, Any] = {}
        for i, agent in enumerate(self.agents):
            vector_infos = self._add_info(vector_infos, infos[agent], i)
        return np.stack([obs[a] for a in self.agents]), vector_infos

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"drivesim/MultiCar-v0: actions must have shape {self.action_space.shape} "
                             f"(one [steering, throttle] a car), got {actions.shape}")
        obs, rewards, terms, truncs, infos = self.cars.step(dict(zip(self.agents, actions)))
        vector_infos: dict[str, Any] = {}
        for i, agent in enumerate(self.agents):
            info = infos[agent]
            if terms[agent] or truncs[agent]:
                vector_infos = self._add_info(vector_infos, {"final_obs": obs[agent], "final_info": info}, i)
                obs[agent], info = self.cars.respawn(agent)
            vector_infos = self._add_info(vector_infos, info, i)
        return (np.stack([obs[a] for a in self.agents]), np.array([rewards[a] for a in self.agents], np.float64),
                np.array([terms[a] for a in self.agents]), np.array([truncs[a] for a in self.agents]), vector_infos)

    def close_extras(self, **kwargs: Any) -> None:
        self.cars.close()
