"""Writing result files atomically: a reader (or a rerun after a crash) sees the old file or the new
one, never half of one."""

from __future__ import annotations

import json
import os
import secrets
import stat
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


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


def writable_folder(path: str | os.PathLike[str]) -> Path:
    """``path`` made if missing and probed with a temporary file of its own name (two processes starting at
    once do not race); ``OSError`` where nothing can be written there."""
    folder = Path(path)
    folder.mkdir(parents=True, exist_ok=True)
    probe = folder / f".write-test-{os.getpid()}-{secrets.token_hex(4)}"
    os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    probe.unlink()
    return folder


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


class FileContentError(ValueError):
    """A file whose content cannot be read as what it should be; the message names the cause (the caller
    names the file)."""


def read_json(path: str | os.PathLike[str]) -> object:
    """The JSON value in ``path`` (UTF-8). Anything its content raises (bad UTF-8, bad JSON, nesting 100,000
    deep: ``RecursionError``, a 5,000-digit number) is a :class:`FileContentError`; an ``OSError`` (missing,
    unreadable, a symlink loop) is raised as it is."""
    text = read_text(path)
    try:
        return json.loads(text)
    except Exception as exc:  # noqa: BLE001  (whatever the content raises is damage, named by the caller)
        raise FileContentError(f"{type(exc).__name__}: {exc}") from None


def check_regular_file(path: str | os.PathLike[str]) -> None:
    """``FileContentError`` unless ``path`` (symlinks followed) is a regular file: a pipe would block a read
    forever, a device could be endless; ``OSError`` where it cannot be looked at (missing, a symlink loop)."""
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise FileContentError("not a regular file (a pipe, a device or a folder)")


def read_text(path: str | os.PathLike[str]) -> str:
    """The UTF-8 text in the regular file ``path``; bad UTF-8 or a pipe is a :class:`FileContentError`, a
    missing or unreadable file an ``OSError``."""
    check_regular_file(path)
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileContentError(f"not UTF-8 text ({exc})") from None


def check_npy_header(handle: Any, size: int) -> None:
    """``ValueError`` unless the ``.npy`` data ``handle`` starts (``size`` bytes in all) has a header whose shape and
    dtype fit the bytes after it, and no object dtype; reads the header, so the handle is past it after."""
    version = np.lib.format.read_magic(handle)
    shape, _, dtype = (np.lib.format.read_array_header_1_0(handle) if version == (1, 0)
                       else np.lib.format.read_array_header_2_0(handle))
    if dtype.hasobject:
        raise ValueError("it holds Python objects")
    claimed = int(np.prod(shape, dtype=np.float64) * dtype.itemsize)
    if claimed > size - handle.tell():
        raise ValueError(f"its header claims {claimed} bytes of data, the file holds {size - handle.tell()}")


def read_npy(path: str | os.PathLike[str], files: zipfile.ZipFile | None = None, member: str = "") -> np.ndarray:
    """The array in the ``.npy`` file ``path`` (or the ``member`` of the open archive ``files``), its header
    checked against the bytes the file holds before anything is allocated (a header claiming 5e9 values is
    damage, not a 37 GiB allocation); no object arrays. Anything the content raises is a
    :class:`FileContentError`; an ``OSError`` is raised as it is."""
    try:
        if files is None:
            check_regular_file(path)
            size = os.path.getsize(path)
            opened = open(path, "rb")  # noqa: SIM115  (closed below)
        else:
            info = files.getinfo(member)
            size, opened = info.file_size, files.open(info)
    except OSError:
        raise
    except Exception as exc:  # noqa: BLE001  (a damaged archive)
        raise FileContentError(f"{type(exc).__name__}: {exc}") from None
    with opened as handle:
        try:
            check_npy_header(handle, size)
            handle.seek(0)
            return np.lib.format.read_array(handle, allow_pickle=False)
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001  (whatever a damaged header or body raises)
            raise FileContentError(f"{type(exc).__name__}: {exc}") from None
