"""The daemon's small state files: read one that may not exist yet, replace one so that a crash leaves
the old content or the new, never a mixture."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from bridge.errors import ConfigError

__all__ = ["read_state_file", "replace_file"]


def replace_file(path: Path, data: bytes, *, durable: bool) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and ``os.replace``.

    ``durable``: also fsync the file and the directory, so a power cut keeps it
    (the mission's state); without, a killed process still leaves a whole file,
    since the page cache outlives it (a figure rewritten every second, where an
    fsync a second would wear the flash for nothing).  OSError is the caller's;
    the old file is intact then.
    """
    fd, temp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    temp = Path(temp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(temp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temp.unlink()
        raise
    if durable:
        dir_fd = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def read_state_file(path: Path, what: str) -> bytes | None:
    """The bytes of ``path``; None when there is none (nothing saved yet); ConfigError naming it when unreadable."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror}") from None
