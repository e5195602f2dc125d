"""drivesim: a pymunk top-down car with ray-cast sensors as Gymnasium environments.

``import drivesim`` registers ``drivesim/Track-v0`` and ``drivesim/RandomTrack-v0``::

    import gymnasium as gym
    env = gym.make("drivesim:drivesim/Track-v0", track="oval")

Public API: :class:`DriveEnv`, :class:`RandomTrackEnv`, :class:`EnvConfig` (and its
:class:`EnvConfigError`),
:class:`ReferenceDriver`, the :mod:`drivesim.tracks` module (``Track``, ``load_track``,
``list_tracks``, ``generate_track``, ``TrackError``) and :mod:`drivesim.video`
(``record_episode``).
"""

from __future__ import annotations

from . import tracks, video
from .driver import ReferenceDriver
from .config import EnvConfig, EnvConfigError, observation_settings
from .env import ActionError, DriveEnv, RandomTrackEnv
from .registration import check_env_kwargs, fixed_track_env, is_drivesim_env, register_envs
from .tracks import Track, TrackError, generate_track, list_tracks, load_track

__all__ = [
    "DriveEnv",
    "RandomTrackEnv",
    "ActionError",
    "EnvConfig",
    "EnvConfigError",
    "ReferenceDriver",
    "Track",
    "TrackError",
    "tracks",
    "video",
    "load_track",
    "list_tracks",
    "generate_track",
    "check_env_kwargs",
    "fixed_track_env",
    "is_drivesim_env",
    "observation_settings",
    "parallel_env",
]

__version__ = "0.1.0"


def parallel_env(num_cars: int = 2, **env_kwargs):
    """``num_cars`` controllable cars on one track, as a PettingZoo ``ParallelEnv`` (needs the
    ``multi`` extra); ``env_kwargs`` are ``drivesim/Track-v0``'s. See :mod:`drivesim.multi`."""
    from .multi import parallel_env as make

    return make(num_cars, **env_kwargs)

register_envs()
