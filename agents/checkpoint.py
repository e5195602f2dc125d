"""Checkpoints: one `torch.save`d dict of tensors and plain Python values (networks,
optimisers, normalisation statistics, config, counters, the env id and kwargs, and a
description of the spaces). Written atomically (temp file + os.replace); loaded with
`torch.load(weights_only=True)`, so loading never executes code. Inspect one with
`python -c "import torch; print(torch.load('checkpoint.pt', weights_only=True).keys())"`."""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

FORMAT = "drivesim-agents-checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "algo", "env_id", "env_kwargs", "config", "observation_space", "action_space", "agent", "counters")


class CheckpointError(Exception):
    """A checkpoint is missing, corrupt, of another format, or does not match the env."""


def non_finite(state: Any, prefix: str = "") -> list[str]:
    """Dotted names of the tensors in a (nested) state dict holding NaN or infinity."""
    if isinstance(state, torch.Tensor):
        return [prefix] if state.is_floating_point() and not bool(torch.isfinite(state).all()) else []
    if isinstance(state, dict):
        return [name for k, v in state.items() for name in non_finite(v, f"{prefix}.{k}" if prefix else str(k))]
    if isinstance(state, (list, tuple)):
        return [name for i, v in enumerate(state) for name in non_finite(v, f"{prefix}.{i}")]
    if isinstance(state, np.ndarray) and state.dtype.kind == "f":
        return [] if np.isfinite(state).all() else [prefix]
    if isinstance(state, float) and not np.isfinite(state):
        return [prefix]
    return []


def space_spec(space: gym.Space) -> dict[str, Any]:
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, gym.spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "low": space.low.astype(np.float64).flatten().tolist(),
                "high": space.high.astype(np.float64).flatten().tolist(), "dtype": str(space.dtype)}
    raise CheckpointError(f"unsupported space {space}")


def space_from_spec(spec: dict[str, Any]) -> gym.Space:
    if spec["type"] == "Discrete":
        return gym.spaces.Discrete(spec["n"], start=spec.get("start", 0))
    shape, dtype = tuple(spec["shape"]), np.dtype(spec["dtype"])
    return gym.spaces.Box(np.array(spec["low"], dtype).reshape(shape), np.array(spec["high"], dtype).reshape(shape), shape, dtype=dtype)


def _describe(spec: dict[str, Any]) -> str:
    return f"Discrete({spec['n']})" if spec["type"] == "Discrete" else f"Box(shape={tuple(spec['shape'])})"


def check_compatible(trained, env, env_id: str) -> None:
    """Raise CheckpointError unless `env` has the observation and action spaces that
    `trained` was made for. `trained` is anything with `observation_space` and
    `action_space` (Gymnasium spaces) and `env_id` (the env it was trained on): a loaded
    policy, or the RunState of a run being resumed. `env` is anything with the two
    spaces (an env, a collector); `env_id` names it in the message.

    The one check between a policy and an env: `evaluate`, `resume`, and the CLI's
    `eval` and `regress` all call it."""
    for what in ("observation", "action"):
        saved = space_spec(getattr(trained, f"{what}_space"))
        actual = getattr(env, f"{what}_space")
        try:
            have = space_spec(actual)
        except CheckpointError:
            raise CheckpointError(f"env {env_id!r} has an unsupported {what} space {actual}") from None
        same = have["type"] == saved["type"] and (
            have.get("n") == saved.get("n") if have["type"] == "Discrete"
            else have["shape"] == saved["shape"] and np.allclose(have["low"], saved["low"]) and np.allclose(have["high"], saved["high"]))
        if not same:
            raise CheckpointError(f"checkpoint {what} space {_describe(saved)} does not match env {env_id!r} {what} space {_describe(have)}"
                                  f" (the checkpoint was trained on {trained.env_id!r})")


def atomic_write_bytes(path: str | Path, data: bytes | None = None, write=None) -> Path:
    """Write `data` (or call `write(fh)`) to a temporary file beside `path`, fsync and
    os.replace it: a crash leaves the old file or the new one, never a part. The file gets
    0666 minus the umask, like any plain open() (mkstemp's 0600 would hide shared files)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as fh:
            if write is not None:
                write(fh)
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Written atomically (see `atomic_write_bytes`)."""
    payload = {"format": FORMAT, "version": VERSION, **payload}
    return atomic_write_bytes(path, write=lambda fh: torch.save(payload, fh))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} not found")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated file, not a zip, pickled code refused, ...
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or not a drivesim checkpoint ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(path)!r} is not a drivesim agents checkpoint")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {str(path)!r} has format version {ckpt.get('version')!r}; this code reads version {VERSION}")
    missing = [k for k in REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r} is missing {', '.join(missing)}")
    bad = non_finite(ckpt["agent"])
    if bad:
        raise CheckpointError(f"checkpoint {str(path)!r} holds non-finite weights (NaN or infinity) in "
                              f"{', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}: the training that wrote it diverged")
    return ckpt
