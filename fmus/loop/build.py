"""Compile the closed-loop engine (``fmus/loop/loop.c``) to a shared library, cached by content.

The engine links nothing: the plant FMU's FMI functions and the controller core's
functions reach it as pointers (``orchestrator/engine.py``), so it is one small file. The
library lives next to the controller core's (:func:`fmus.controller.build.cache_dir`),
named by a SHA-256 over the source, the flags and the builder version, and is renamed into
place atomically, so concurrent builders never see a partial file.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from fmus.controller.build import cache_dir
from swdelay.errors import FMUError

LOOP_DIR = Path(__file__).resolve().parent
SOURCE = LOOP_DIR / "loop.c"
# -ffp-contract=off: t_k = t0 + k h is computed as in Python, never as a fused multiply-add
CFLAGS = ("-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off", "-fPIC",
          "-Wall", "-Wextra", "-Wpedantic", "-Werror")
BUILDER_VERSION = "1"
LIBRARY_STEM = "swdelay_loop"

_memo: dict[str, Path] = {}


def content_hash() -> str:
    """SHA-256 over the builder version, the flags and the source."""
    h = hashlib.sha256(f"{LIBRARY_STEM}/{BUILDER_VERSION}/{' '.join(CFLAGS)}/".encode())
    h.update(SOURCE.read_bytes())
    return h.hexdigest()


def library_path() -> Path:
    """Return the cached shared library of the engine, compiling it on first use.

    Raises
    ------
    FMUError
        If no C compiler is found or compilation fails (with the compiler's messages).
    """
    target = cache_dir() / f"{LIBRARY_STEM}-{content_hash()[:20]}.so"
    key = str(target)
    if key in _memo and target.is_file():
        return target
    if not target.is_file():
        _compile(target)
    _memo[key] = target
    return target


def _compile(target: Path) -> None:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise FMUError(f"C compiler {cc!r} not found; install gcc or set CC to a C99 compiler")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, staged = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part",
                                  dir=target.parent)
    os.close(fd)
    try:
        cmd = [cc, *CFLAGS, "-shared", str(SOURCE), "-o", staged, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FMUError(f"compiling the closed-loop engine failed ({' '.join(cmd)}):\n"
                           f"{proc.stderr}")
        os.replace(staged, target)
    finally:
        if os.path.exists(staged):
            os.unlink(staged)
