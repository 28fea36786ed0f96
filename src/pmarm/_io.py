"""Atomic file writes: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["write_atomic", "write_with", "write_npz"]


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder, fsync, rename."""
    write_with(path, lambda tmp: Path(tmp).write_bytes(data))


def write_with(path: str | os.PathLike, write) -> None:
    """Atomic write by a library that writes files itself: ``write(tmp)`` writes a temporary
    file in the same folder (with ``path``'s suffix, for writers that go by it), which is
    fsynced and renamed to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                               suffix=f".tmp{path.suffix}")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.unlink(tmp)  # the library creates it
        write(tmp)
        os.chmod(tmp, 0o666 & ~umask)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_npz(path: str | os.PathLike, **arrays) -> None:
    """``np.savez`` of ``arrays`` to ``path``, written atomically (:func:`write_with`; straight
    to the temporary file: a learned memory of 17 MB is not copied through a buffer first)."""
    import numpy as np

    def write(tmp):
        with open(tmp, "wb") as f:  # a file, not a name: np.savez would add ".npz" to one
            np.savez(f, **arrays)

    write_with(path, write)
