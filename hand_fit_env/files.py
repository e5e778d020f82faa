"""Writing result files atomically: a reader (or a rerun after a crash) sees the old file or the new
one, never half of one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` through a temporary file in the same folder and a
    rename, with the mode a plain ``open()`` would give (``0o666`` less the umask); returns ``path``."""
    path = Path(path)
    with atomic_path(path) as temporary:
        temporary.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to (for writers that take a file name: video, plots);
    renamed to ``path`` when the block ends without an error, removed otherwise. The suffix is kept, so
    writers that choose a format by suffix still do."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".part{path.suffix}")
    os.close(fd)
    temporary = Path(name)
    try:
        os.chmod(temporary, 0o666 & ~_umask())
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class ResultWriteError(RuntimeError):
    """A result file could not be written into the folder ``out`` (a full disk, a folder gone); the message
    names the folder, the file where known, and the cause."""

    def __init__(self, out: str | os.PathLike[str], cause: OSError) -> None:
        where = f" ({cause.filename})" if cause.filename else ""
        super().__init__(f"could not write to {out}{where}: {cause.strerror or cause}")
        self.cause = cause
