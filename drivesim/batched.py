"""N independent drivesim envs stepped in one call: the vector entry point of
``drivesim/Track-v0`` and ``drivesim/RandomTrack-v0``::

    envs = gymnasium.make_vec("drivesim/RandomTrack-v0", num_envs=64, vectorization_mode="vector_entry_point")
    obs, infos = envs.reset(seed=0)          # sub-env i seeded 0 + i, each on its own track
    obs, rewards, terminations, truncations, infos = envs.step(actions)   # actions (64, 2)

One implementation: the sub-envs are :class:`drivesim.env.DriveEnv` objects (their worlds,
cars, progress, random streams, randomisation, traffic and rendering), and a lone
``Track-v0`` is the case N = 1. Sub-env ``i`` of a batched env seeded ``s_i`` gives bitwise
the trajectory of a lone env seeded ``s_i`` with the same actions: the same observations,
rewards, terminations, truncations and infos.

Contract (Gymnasium 1.x vector API):

- ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``: when a sub-env's episode
  ends, the observation returned for it is already the first of its next episode, and
  ``infos["final_obs"][i]`` / ``infos["final_info"]`` hold the last ones, exactly as
  ``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` gives them;
- ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i``; ``seed=[s_0, .., s_{N-1}]`` one by
  one (``None`` entries unseeded); ``options`` go to every sub-env, and
  ``options["reset_mask"]`` (a bool array) resets only the sub-envs it marks, as
  ``SyncVectorEnv`` does;
- ``infos`` are batched as ``SyncVectorEnv`` batches them (arrays and ``_key`` masks);
- ``actions`` must have shape ``(num_envs, 2)`` and be finite: anything else is a
  :class:`drivesim.ActionError` naming the problem, before any sub-env moves.

Where the speed comes from: see :mod:`drivesim._batch` (the fast path: every car's tyre model
and the physics steps in one compiled call, every ray at once, one observation array).
Sub-envs whose settings the fast path does not cover (traffic, ray hit info, motion or grip
readings, rendering) are stepped one by one through ``DriveEnv.step``: the same results,
without the speed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._batch import BatchCore
from .env import ActionError, DriveEnv, RandomTrackEnv, _check_action

__all__ = ["DriveVectorEnv", "TrackVectorEnv", "RandomTrackVectorEnv", "MAX_ENVS"]

#: the most sub-envs one batched env holds
MAX_ENVS = 4096


class DriveVectorEnv(VectorEnv):
    """``num_envs`` independent sub-envs of ``env_class`` (``DriveEnv`` or ``RandomTrackEnv``),
    each with the keyword arguments ``env_kwargs`` (those of ``gymnasium.make``); see the module."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}
    env_class: type[DriveEnv] = DriveEnv

    def __init__(self, num_envs: int = 1, **env_kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= MAX_ENVS:
            raise ValueError(f"drivesim: num_envs must be an integer from 1 to {MAX_ENVS}, got {num_envs!r}")
        self.num_envs = n = int(num_envs)
        self.envs = [self.env_class(**env_kwargs) for _ in range(n)]
        first = self.envs[0]
        self.config = first.config
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.metadata = {**type(self).metadata, "render_fps": first.metadata["render_fps"]}
        self.render_mode = first.render_mode
        self._obs = np.zeros((n, *self.single_observation_space.shape), dtype=np.float32)
        self._rewards = np.zeros(n, dtype=np.float64)
        self._terminations = np.zeros(n, dtype=np.bool_)
        self._truncations = np.zeros(n, dtype=np.bool_)
        self._has_reset = False
        self._core = BatchCore(self.envs, self._add_info)

    # -- gym vector API ------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        seeds = self._seeds(seed)
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if options is not None and "reset_mask" in options:  # SyncVectorEnv's partial reset
            options = dict(options)
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray) or mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"drivesim: options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},) "
                                 f"with at least one True, got {mask!r}")
            if not self._has_reset and not mask.all():
                raise RuntimeError("drivesim: the first reset() must reset every sub-env")
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask).tolist():
            self._obs[i], info = self.envs[i].reset(seed=seeds[i], options=options)
            infos = self._add_info(infos, info, i)
            self._core.attach(i)
        self._has_reset = True
        return self._obs.copy(), infos

    def step(self, actions):
        if not self._has_reset:
            raise RuntimeError("drivesim: call reset() before step()")
        controls = self._check_actions(actions)
        core, obs = self._core, self._obs
        rewards, terms, truncs = self._rewards, self._terminations, self._truncations
        finished = core.step(controls, obs, rewards, terms, truncs) if len(core.fast_idx) else {}
        infos = core.infos() if len(core.fast_idx) else {}
        final: dict[int, dict[str, Any]] = {}
        for i in np.flatnonzero(~core.fast).tolist():
            finished[i] = self.envs[i].step(controls[i])
        for i, (o, r, te, tr, info) in finished.items():
            obs[i], rewards[i], terms[i], truncs[i] = o, r, te, tr
            if te or tr:  # SyncVectorEnv keeps a finished episode's info for final_info only
                final[i] = info
            else:
                infos = self._add_info(infos, info, i)
        for i in np.flatnonzero(terms | truncs).tolist():  # same-step autoreset
            last = final[i] if i in final else core.info_dict(i)
            infos = self._add_info(infos, {"final_obs": obs[i].copy(), "final_info": last}, i)
            obs[i], info = self.envs[i].reset()
            infos = self._add_info(infos, info, i)
            core.attach(i)
        return obs.copy(), rewards.copy(), terms.copy(), truncs.copy(), infos

    def render(self):
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    # -- input checks ----------------------------------------------------------------------
    def _seeds(self, seed) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"drivesim: seed must be >= 0, got {seed}")
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ValueError(f"drivesim: a list of seeds must have num_envs={n} entries, got {len(seed)}")
            return [None if s is None else int(s) for s in seed]
        raise TypeError(f"drivesim: seed must be None, an int or a list of num_envs ints, got {seed!r}")

    def _check_actions(self, actions) -> np.ndarray:
        """``(num_envs, 2)`` float64 controls clipped to [-1, 1]; a malformed or non-finite
        batch raises :class:`ActionError` naming the problem (and the sub-env)."""
        try:
            a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        except (TypeError, ValueError):
            raise ActionError(actions, f"an array of shape ({self.num_envs}, 2), one [steering, throttle] a sub-env") from None
        if a.dtype.kind not in "biuf":
            for row in np.atleast_1d(a)[:1]:
                _check_action(row)  # names the kind (strings, complex numbers, ...)
            raise ActionError(actions, f"an array of shape ({self.num_envs}, 2) of real numbers")
        if a.shape != (self.num_envs, 2):
            raise ActionError(actions, f"an array of shape ({self.num_envs}, 2), one [steering, throttle] a sub-env, "
                                       f"not {a.shape}")
        a = np.asarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1)).tolist()
            raise ActionError(actions, f"finite (sub-envs {bad} are not)")
        return np.maximum(np.minimum(a, 1.0), -1.0)


class TrackVectorEnv(DriveVectorEnv):
    """``gymnasium.make_vec("drivesim/Track-v0", num_envs=N, vectorization_mode="vector_entry_point")``."""

    env_class = DriveEnv


class RandomTrackVectorEnv(DriveVectorEnv):
    """``gymnasium.make_vec("drivesim/RandomTrack-v0", num_envs=N, vectorization_mode="vector_entry_point")``:
    every sub-env draws its own tracks from its own seed."""

    env_class = RandomTrackEnv
