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

from gymnasium.envs.registration import register, registry

from . import tracks, video
from .driver import ReferenceDriver
from .config import EnvConfig, EnvConfigError
from .env import DriveEnv, RandomTrackEnv
from .tracks import Track, TrackError, generate_track, list_tracks, load_track

__all__ = [
    "DriveEnv",
    "RandomTrackEnv",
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
]

__version__ = "0.1.0"

for _id, _entry in (("drivesim/Track-v0", "drivesim.env:DriveEnv"),
                    ("drivesim/RandomTrack-v0", "drivesim.env:RandomTrackEnv")):
    if _id not in registry:
        register(id=_id, entry_point=_entry, disable_env_checker=False)
