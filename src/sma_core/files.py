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
import shutil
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


def replaceable_output(path: str | os.PathLike, marker: str) -> Path:
    """``path`` as an output directory that may be replaced whole: absent, empty, or
    holding ``marker`` (the file an earlier run wrote there, e.g. ``report.json``);
    FileExistsError otherwise, so a user's own files are never deleted."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out} exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not (out / marker).exists():
        raise FileExistsError(f"--out {out} is a non-empty directory without a {marker}: "
                              "refusing to replace it; choose another --out")
    return out


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike):
    """``with atomic_directory(out) as tmp: (tmp / name).write_text(...)``: a temporary
    sibling of ``out`` (mode ``0o777 & ~umask``) renamed to ``out`` when the block
    succeeds, an existing ``out`` replaced only then; on an exception the temporary
    directory is removed and ``out`` is untouched."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
        yield tmp
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.rmdir(old)
            os.rename(out, old)
        os.rename(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


__all__ = ["atomic_directory", "atomic_file", "current_umask", "replaceable_output"]
