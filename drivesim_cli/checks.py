"""Checks the commands make before they start work, so that bad input is a clear error
(exit status 2) up front and never a traceback after minutes of training or simulation:
output paths that cannot be written, env ids, and the env id a checkpoint names."""

from __future__ import annotations

import argparse
import os
import secrets
from pathlib import Path

from drivesim_cli import CLIError

# Modules a checkpoint's "module:Name-v0" env id may make us import: the project's own.
# Any other module named in a checkpoint is never imported (it could run any code);
# an id that Gymnasium already has registered is used without its module prefix.
TRUSTED_ENV_MODULES = ("drivesim", "scenarios")


def seed(text: str) -> int:
    """argparse type: a seed is an integer >= 0 (Gymnasium refuses negative seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _probe(directory: Path) -> None:
    """Raise OSError unless a file can be created in ``directory`` (os.access says yes to
    root even on /proc, so really try)."""
    probe = directory / f".drivesim-write-test.{secrets.token_hex(4)}"
    fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    os.close(fd)
    os.unlink(probe)


def _writable_parent(path: Path, option: str) -> None:
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise CLIError(f"{option} {str(path)!r}: {str(ancestor)!r} is a file, not a directory")
    try:
        _probe(ancestor)
    except OSError as err:
        raise CLIError(f"{option} {str(path)!r}: cannot write in {str(ancestor)!r} ({err.strerror or err})") from None


def writable_file(path: str | os.PathLike, option: str) -> Path:
    """``path`` can be (re)written as a file; else CLIError naming ``option``."""
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{option} {str(path)!r} is a directory; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise CLIError(f"{option} {str(path)!r} is read-only")
    _writable_parent(path, option)
    return path


def writable_dir(path: str | os.PathLike, option: str) -> Path:
    """``path`` is, or can be made, a directory we can write in; else CLIError."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CLIError(f"{option} {str(path)!r} is a file, not a directory")
    if path.is_dir():
        try:
            _probe(path)
        except OSError as err:
            raise CLIError(f"{option} {str(path)!r}: cannot write in it ({err.strerror or err})") from None
    else:
        _writable_parent(path, option)
    return path


def register_envs() -> None:
    """Import the packages that register Gymnasium ids (the project's own: always installed)."""
    for name in TRUSTED_ENV_MODULES:
        __import__(name)


def check_env(env_id: str) -> None:
    """``env_id`` (given by the user) is a registered Gymnasium id, or ``module:id`` whose
    module registers it."""
    import gymnasium as gym

    if ":" in env_id:  # "module:ns/Name-v0": gymnasium imports the module itself
        module = env_id.split(":", 1)[0]
        try:
            __import__(module)
        except ImportError as err:
            raise CLIError(f"unknown env {env_id!r}: cannot import module {module!r} ({err})") from None
        env_id = env_id.split(":", 1)[1]
    if env_id not in gym.registry:
        close = [k for k in gym.registry if env_id.lower().split("-")[0] in k.lower()][:5]
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise CLIError(f"unknown env {env_id!r}: not a registered Gymnasium id{hint}")


def checkpoint_env_id(env_id: str, checkpoint: str | os.PathLike) -> str:
    """The env id to make for a checkpoint that names ``env_id``, without importing any
    module it names outside the project: ``drivesim:...`` and ``scenarios:...`` import
    those packages; ``other:ID`` is ``ID`` if Gymnasium has it registered; anything else
    (and an unregistered id) is a CLIError asking for ``--env``."""
    import gymnasium as gym

    register_envs()
    if not isinstance(env_id, str) or not env_id:
        raise CLIError(f"checkpoint {str(checkpoint)!r} names no env id ({env_id!r}); pass --env ID")
    module, _, bare = env_id.rpartition(":")
    if module and module.split(".")[0] not in TRUSTED_ENV_MODULES:
        if bare in gym.registry:
            return bare
        raise CLIError(f"checkpoint {str(checkpoint)!r} names env {env_id!r} from module {module!r}: drivesim does not "
                       f"import modules named in a checkpoint (only {', '.join(TRUSTED_ENV_MODULES)}); "
                       "pass --env ID to choose the env")
    if module:
        try:
            __import__(module)
        except ImportError as err:
            raise CLIError(f"checkpoint {str(checkpoint)!r} names env {env_id!r}, whose module cannot be imported "
                           f"({err}); pass --env ID") from None
    if bare not in gym.registry:
        raise CLIError(f"checkpoint {str(checkpoint)!r} names env {env_id!r}, which is not a registered Gymnasium id "
                       "here; pass --env ID to choose the env")
    return env_id


def make_env(env_id: str, env_kwargs: dict, **extra):
    """``gymnasium.make(env_id, **env_kwargs, **extra)``, with a bad setting (a malformed
    track, an out-of-range keyword, an unknown id) as a CLIError naming it."""
    import gymnasium as gym

    register_envs()
    if ":" not in env_id and env_id not in gym.registry:
        import highway_env  # noqa: F401  (a dependency: its ids, racetrack-v0 ..., are registered on import)
    try:
        return gym.make(env_id, **env_kwargs, **extra)
    except gym.error.Error as err:
        raise CLIError(f"cannot make env {env_id!r}: {err}") from None
    except (TypeError, ValueError) as err:  # drivesim's TrackError and setting errors are ValueErrors
        raise CLIError(f"cannot make env {env_id!r} with {env_kwargs!r}: {err}") from None
