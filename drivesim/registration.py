"""drivesim's Gymnasium ids, and the questions other packages ask about an env id.

- :func:`register_envs` registers ``drivesim/Track-v0``, ``drivesim/RandomTrack-v0`` and
  ``drivesim/MultiCar-v0`` (``import drivesim`` does it): the last is several cars of one world
  as a vector env (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``, see
  :mod:`drivesim.multi_vector`), and ``gymnasium.make`` of it one car alone (``Track-v0``);
- :func:`env_class` / :func:`is_drivesim_env`: is an id (``drivesim/...`` or
  ``drivesim:drivesim/...``) a drivesim env, and which class;
- :func:`check_env_kwargs`: validate ``gymnasium.make``'s keyword arguments for an id as the
  env would (settings, track, obstacles, start) without building it: an
  :class:`drivesim.config.EnvConfigError` names the key;
- :func:`fixed_track_env`: the env id and settings that drive one given track, for a drivesim
  env id and its settings (a random-track env becomes its one-track twin).
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator, register, registry

from .config import EnvConfig

__all__ = ["TRACK_ID", "RANDOM_TRACK_ID", "MULTI_CAR_ID", "register_envs", "env_class", "is_drivesim_env", "check_env_kwargs",
           "fixed_track_env"]

TRACK_ID = "drivesim/Track-v0"
RANDOM_TRACK_ID = "drivesim/RandomTrack-v0"
MULTI_CAR_ID = "drivesim/MultiCar-v0"
ENTRY_POINTS = {TRACK_ID: "drivesim.env:DriveEnv", RANDOM_TRACK_ID: "drivesim.env:RandomTrackEnv",
                MULTI_CAR_ID: "drivesim.env:DriveEnv"}
VECTOR_ENTRY_POINTS = {TRACK_ID: "drivesim.batched:TrackVectorEnv", RANDOM_TRACK_ID: "drivesim.batched:RandomTrackVectorEnv",
                       MULTI_CAR_ID: "drivesim.multi_vector:MultiCarVectorEnv"}


def register_envs() -> None:
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
                     disable_env_checker=False)


def _spec(env_id: str):
    try:
        return gym.spec(env_id.split(":", 1)[-1])
    except gym.error.Error:
        return None


def env_class(env_id: str) -> type | None:
    """The :class:`drivesim.DriveEnv` subclass registered as ``env_id`` (a module prefix
    ``drivesim:`` allowed), or None if the id is not a drivesim env."""
    from .env import DriveEnv

    spec = _spec(env_id)
    if spec is None:
        return None
    try:
        creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    except (gym.error.Error, ImportError, AttributeError):
        return None
    return creator if isinstance(creator, type) and issubclass(creator, DriveEnv) else None


def is_drivesim_env(env_id: str) -> bool:
    """True for ids whose env is a drivesim DriveEnv (``drivesim/...`` or ``drivesim:drivesim/...``)."""
    return env_class(env_id) is not None


def check_env_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> EnvConfig:
    """The validated config that ``gymnasium.make(env_id, **kwargs)`` would build, checked as
    the env checks it (for a fixed-track env the track is loaded and the obstacles and start
    placed) but without building the world. Raises ``ValueError`` for an id that is not a
    drivesim env, :class:`drivesim.config.EnvConfigError` naming the key for a bad setting."""
    cls = env_class(env_id)
    if cls is None:
        raise ValueError(f"{env_id!r} is not a drivesim env (drivesim's: {', '.join(ENTRY_POINTS)})")
    return cls.check_settings({**(_spec(env_id).kwargs or {}), **kwargs})


def fixed_track_env(env_id: str, env_kwargs: Mapping[str, Any], track: Any) -> tuple[str, dict[str, Any]]:
    """The env id and settings that drive ``track`` with ``env_id``'s settings: a random-track env
    (e.g. a checkpoint's training env) becomes ``drivesim/Track-v0`` (keeping a module prefix),
    its ``track_seed_range`` and ``track_generator`` dropped; every other setting is kept."""
    cls = env_class(env_id)
    if cls is None:
        raise ValueError(f"{env_id!r} is not a drivesim env: only drivesim envs drive a given track")
    kwargs = {k: v for k, v in env_kwargs.items() if k not in ("track_seed_range", "track_generator")}
    kwargs["track"] = track
    if cls.random_track:
        prefix, _, _ = env_id.rpartition(":")
        env_id = f"{prefix}:{TRACK_ID}" if prefix else TRACK_ID
    return env_id, kwargs
