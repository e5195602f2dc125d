"""Checkpoint names the CLI understands beside paths: ``pretrained`` is the hybrid driver
shipped with the package, ``pretrained-robust`` the one for the randomised world (both made by
the commands in ``drivesim_cli/pretrained/README.md``)."""

from __future__ import annotations

from pathlib import Path

from drivesim_cli import CLIError

PRETRAINED_DIR = Path(__file__).parent / "pretrained"
PRETRAINED = {"pretrained": "hybrid-driver.pt", "pretrained-robust": "hybrid-robust-driver.pt"}


def resolve_checkpoint(name_or_path: str) -> Path:
    """A shipped checkpoint's name, a checkpoint file, or a run directory holding checkpoint.pt."""
    if name_or_path in PRETRAINED:
        path = PRETRAINED_DIR / PRETRAINED[name_or_path]
        if not path.is_file():
            raise CLIError(f"--checkpoint {name_or_path}: the shipped checkpoint {path} is missing from this installation")
        return path
    path = Path(name_or_path)
    if not path.exists():
        names = ", ".join(PRETRAINED)
        raise CLIError(f"--checkpoint {name_or_path!r}: no such file or directory (shipped checkpoints: {names})")
    return path


def split_checkpoints(spec: str, option: str) -> list[str]:
    """The checkpoint names of a comma-separated list (an ensemble); an empty one is refused, named by ``option``."""
    names = [x.strip() for x in spec.split(",")]
    if not all(names):
        raise CLIError(f"{option} {spec!r} names an empty checkpoint")
    return names
