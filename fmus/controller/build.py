"""Compile the controller core (``fmus/controller/*.c``) to a shared library, cached by content.

The core is compiled together with the plant's matrix exponential (``plant_expm`` of
``fmus/common/linalg.c``, the generic FMI glue's), so the controller's coefficient tables
come from the same expm as the plant's transitions. :data:`EXPM_SOURCE` is the one place
that says where that file lives.

The library is named by a SHA-256 over the sources, the flags and the builder version and
renamed into place atomically, so concurrent builders never see a partial file (the same
approach as ``fmus/build.py``, duplicated here in a few lines so that this module does not
depend on the plant builder's internals).
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from fmus.packaging import build_lock
from swdelay.errors import FMUError

CORE_DIR = Path(__file__).resolve().parent
_COMMON = CORE_DIR.parent / "common"
#: The plant's matrix exponential and the headers it needs (linalg.h, runtime.h).
EXPM_SOURCE = _COMMON / "linalg.c"
EXPM_HEADERS = ("linalg.h", "runtime.h")
C_SOURCES = ("predictor.c", "step.c", "params.c", "tables.c", "sums.c", "state.c", "conv.c",
             "pocketfft.c")
HEADERS = ("predictor.h", "core.h", "tables.h", "conv.h", "pocketfft.h")
CFLAGS = ("-std=c99", "-O3", "-flto", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
BUILDER_VERSION = "3"
LIBRARY_STEM = "swdelay_controller_core"

_memo: dict[str, Path] = {}


@functools.cache
def source_files() -> dict[str, bytes]:
    """Every file that goes into the library, by name (read once)."""
    files = {name: (CORE_DIR / name).read_bytes() for name in C_SOURCES + HEADERS}
    files["expm/" + EXPM_SOURCE.name] = EXPM_SOURCE.read_bytes()
    for header in EXPM_HEADERS:
        files[f"expm/{header}"] = (_COMMON / header).read_bytes()
    return files


def content_hash() -> str:
    """SHA-256 over the builder version, the flags and every source file."""
    flags = " ".join(CFLAGS)
    h = hashlib.sha256(f"{LIBRARY_STEM}/{BUILDER_VERSION}/{flags}/".encode())
    for name, data in sorted(source_files().items()):
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()


def cache_dir() -> Path:
    """``$SWDELAY_CACHE`` if set, else ``~/.cache/swdelay``; libraries live in ``controller/``."""
    root = os.environ.get("SWDELAY_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "swdelay") / "controller"


def compile_command(out: Path, extra: tuple[str, ...] = ()) -> list[str]:
    """The compiler command that builds the shared library ``out``."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise FMUError(f"C compiler {cc!r} not found; install gcc or set CC to a C99 compiler")
    includes = [f"-I{CORE_DIR}", f"-I{_COMMON}"]
    return [cc, *CFLAGS, "-shared", *extra, *includes,
            *(str(CORE_DIR / c) for c in C_SOURCES),
            str(EXPM_SOURCE), "-o", str(out), "-lm"]


def library_path() -> Path:
    """Return the cached shared library of the controller core, compiling it on first use.

    Raises
    ------
    FMUError
        If no C compiler is found or compilation fails (with the compiler's messages).
    """
    key = str(cache_dir())
    path = _memo.get(key)
    if path is not None and path.is_file():
        return path
    path = cache_dir() / f"{LIBRARY_STEM}-{content_hash()[:20]}.so"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        with build_lock(path):
            if not path.is_file():
                _compile(path)
    _memo[key] = path
    return path


def _compile(target: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="swdelay-ctrl-") as tmp:
        partial = Path(tmp) / target.name
        cmd = compile_command(partial)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FMUError(f"compiling the controller core failed ({' '.join(cmd)}):\n"
                           f"{proc.stderr}")
        fd, staged = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part",
                                      dir=target.parent)
        os.close(fd)
        try:
            shutil.copyfile(partial, staged)
            os.replace(staged, target)
        finally:
            if os.path.exists(staged):
                os.unlink(staged)
