"""Files written whole or not at all, with the permissions any program's files get.

:func:`atomic_file` writes to a temporary file in the target's directory and
renames it over the target when the writing succeeded, so the target is either
the old file or the whole new one. ``tempfile.mkstemp`` creates its file with
mode 0600, which a rename would carry over; the file is given
``0o666 & ~umask`` instead (0644 with the usual umask 022), as ``open()`` would.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def current_umask() -> int:
    """The process's umask, read without changing it (``Umask:`` of /proc/self/status;
    elsewhere set and restored at once)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w", *, newline: str | None = None,
                permissions: int = 0o666):
    """``with atomic_file(path) as f: f.write(...)``: ``path`` replaced whole on success,
    untouched on an exception (the temporary file removed). The new file's mode is
    ``permissions & ~umask``; its data is flushed to disk before the rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        os.fchmod(fd, permissions & ~current_umask())
        with os.fdopen(fd, mode, newline=newline) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


__all__ = ["atomic_file", "current_umask"]
