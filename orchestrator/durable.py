"""Durable files: atomic replacement and integrity checks (no pandas, no SQLite).

:func:`atomic_write` writes a file so that a crash at any point leaves either the old
content or the new one; :func:`parquet_footer_ok` and :func:`sha256_file` say whether a
stored Parquet file is still whole. Used by :mod:`orchestrator.store` and the batch
summaries.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from collections.abc import Callable
from pathlib import Path

#: Marks a temporary file of :func:`atomic_write` (``<name>.tmp-<uuid>``).
TMP_MARK = ".tmp-"


def fsync_dir(path: Path) -> None:
    """fsync a directory so a rename inside it survives a power cut."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` atomically: ``write(tmp)``, fsync, ``os.replace``, fsync the directory.

    Parameters
    ----------
    path : pathlib.Path
        Final name.
    write : callable
        ``write(tmp_path)`` creates the file at the temporary path (same directory).

    Returns
    -------
    pathlib.Path
        ``path``. On any error the temporary file is removed and the error re-raised; the
        final name is then either absent or still holds its previous complete content.
    """
    path = Path(path)
    tmp = path.with_name(f"{path.name}{TMP_MARK}{uuid.uuid4().hex}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def parquet_footer_ok(path: Path, size: int | None = None) -> str:
    """"" if ``path`` looks like a whole Parquet file, else the reason it does not.

    Checks the size (when given), the leading and trailing ``PAR1`` magic and that the
    footer length fits in the file; cheap (two small reads), no parsing.
    """
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return "series file missing"
    try:
        actual = os.fstat(fd).st_size
        if size is not None and actual != size:
            return f"series file has {actual} bytes; the record says {size}"
        if actual < 12:
            return f"series file has {actual} bytes; not a Parquet file"
        head, tail = os.pread(fd, 4, 0), os.pread(fd, 8, actual - 8)
    finally:
        os.close(fd)
    footer = int.from_bytes(tail[:4], "little")
    if head != b"PAR1" or tail[4:] != b"PAR1" or footer + 12 > actual:
        return "series file has no valid Parquet footer"
    return ""


def sha256_file(path: Path) -> str:
    """sha256 hex digest of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
