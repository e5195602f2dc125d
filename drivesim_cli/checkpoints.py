"""Checkpoint names the CLI understands beside paths: ``pretrained`` is the hybrid driver shipped
with the package (the robust one, trained in the randomised world with traffic), ``pretrained-plain``
the earlier driver of the plain world (the quickstart's recipe: faster on a dry empty road, lost on ice
or in traffic); both made by the commands in ``drivesim_cli/pretrained/README.md``. ``pretrained-robust``,
the robust driver's name before it became ``pretrained``, still names it."""

from __future__ import annotations

from pathlib import Path

from drivesim_cli import CLIError

PRETRAINED_DIR = Path(__file__).parent / "pretrained"
PRETRAINED = {"pretrained": "hybrid-robust-driver.pt", "pretrained-plain": "hybrid-driver.pt"}
#: older names of shipped checkpoints, and the name each is now
ALIASES = {"pretrained-robust": "pretrained"}


def shipped_name(name_or_path: str) -> str | None:
    """The shipped checkpoint's name this names (an alias gives its current name), or None for a path."""
    name = ALIASES.get(name_or_path, name_or_path)
    return name if name in PRETRAINED else None


def resolve_checkpoint(name_or_path: str) -> Path:
    """A shipped checkpoint's name, a checkpoint file, or a run directory holding checkpoint.pt."""
    if (name := shipped_name(name_or_path)) is not None:
        path = PRETRAINED_DIR / PRETRAINED[name]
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
