"""Atomic file writes: a reader, a crash or an interrupt sees the old file or the complete
new one, never a part of either.

The new content goes to a temporary file beside the target (same folder, so the same file
system), is flushed and fsynced, and then ``os.replace``\\ s the target; on any failure
the temporary file is removed and the target is untouched. The file gets the mode a plain
``open()`` would give it (0666 minus the umask), not ``tempfile.mkstemp``'s 0600, so that a
re-written shared file stays readable to whoever could read it before.

    with atomic_write("report.json") as fh:          # text; "wb" for bytes
        json.dump(data, fh)

    with replacing("lap.mp4") as tmp:                # another program writes tmp (ffmpeg)
        encode_to(tmp)

(``agents`` keeps its own copy of the few lines it needs, as it may not import drivesim.)
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_write", "replacing", "temp_path"]


def temp_path(path: str | os.PathLike) -> Path:
    """A fresh hidden name beside ``path`` that keeps its suffix (encoders pick the format
    from it): ``dir/.NAME.<random>.tmp.mp4`` for ``dir/NAME.mp4``."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp{path.suffix}")


@contextlib.contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on any
    exception (or interrupt) it is deleted and ``path`` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"nothing was written to {tmp}")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing (``mode`` ``"w"`` or ``"wb"``); when the
    block ends without an exception it is fsynced and replaces ``path``."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    with replacing(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
        with open(fd, mode, encoding=None if mode == "wb" else encoding, newline=None if mode == "wb" else "") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
