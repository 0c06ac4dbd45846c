"""Compile the closed-loop engine (``fmus/loop/loop.c``) to a shared library, cached by content.

The engine links nothing: the plant FMU's FMI functions and the controller core's
functions reach it as pointers (``orchestrator/engine.py``), so it is one small file. The
library lives next to the controller core's (:func:`fmus.controller.build.cache_dir`),
named by a SHA-256 over the source, the flags and the builder version, and is renamed into
place atomically, so concurrent builders never see a partial file.

The same source with ``advance.c`` is also built as a CPython extension module
(:func:`extension_module`): the Python loop's one call per step, for a tenth of the cost
of a cffi call. It needs Python's headers; where they are missing the loop uses the
library through cffi.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import sysconfig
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
EXTENSION_SOURCE = LOOP_DIR / "advance.c"
#: Python.h defines _POSIX_C_SOURCE itself (200809L, which has clock_gettime)
EXTENSION_CFLAGS = tuple(f for f in CFLAGS if not f.startswith("-D_POSIX_C_SOURCE"))
#: the module's name, as its PyInit_ function says
EXTENSION_NAME = "swdelay_advance"

_memo: dict[str, Path] = {}
_module: list = []


def content_hash(stem: str = LIBRARY_STEM, flags=CFLAGS, sources=(SOURCE,),
                 extra: str = "") -> str:
    """SHA-256 over the name, the builder version, the flags, ``extra`` and the sources
    (by default: the library's)."""
    h = hashlib.sha256(f"{stem}/{BUILDER_VERSION}/{' '.join(flags)}/{extra}".encode())
    for source in sources:
        h.update(source.read_bytes())
    return h.hexdigest()


def _python_headers() -> tuple[str, str]:
    """(include directory, extension suffix) of this interpreter."""
    return (sysconfig.get_paths()["include"],
            sysconfig.get_config_var("EXT_SUFFIX") or ".so")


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


def extension_module():
    """The CPython extension module of ``advance.c`` (its ``advance(handle, k)``), compiled
    on first use into the cache and loaded once per process; a failure is remembered
    too, so that a process tries (and runs the compiler) once.

    Raises
    ------
    FMUError
        If no C compiler is found, Python's headers (``Python.h``) are missing, or
        compilation or loading fails.
    OSError
        If the cache cannot be written.
    """
    if not _module:
        try:
            _module.append(_build_extension())
        except (FMUError, OSError) as exc:
            _module.append(exc)
    if isinstance(_module[0], BaseException):
        raise _module[0]
    return _module[0]


def _build_extension():
    include, suffix = _python_headers()
    if not (Path(include) / "Python.h").is_file():
        raise FMUError(f"Python's headers are not in {include} (no Python.h); the Python "
                       "loop calls the closed-loop library through cffi")
    digest = content_hash(EXTENSION_NAME, EXTENSION_CFLAGS, (SOURCE, EXTENSION_SOURCE),
                          f"{include}/{suffix}/")
    target = cache_dir() / f"{EXTENSION_NAME}-{digest[:20]}{suffix}"
    if not target.is_file():
        _compile(target, "the Python loop's extension module",
                 [*EXTENSION_CFLAGS, f"-I{include}", str(EXTENSION_SOURCE)])
    spec = importlib.util.spec_from_file_location(EXTENSION_NAME, target)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        raise FMUError(f"loading {target} failed: {exc}") from None
    return module


def _compile(target: Path, what: str = "the closed-loop engine",
             arguments: list[str] | None = None) -> None:
    """Compile ``arguments`` (flags and sources; default: the library's) to ``target``."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise FMUError(f"C compiler {cc!r} not found; install gcc or set CC to a C99 compiler")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, staged = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part",
                                  dir=target.parent)
    os.close(fd)
    try:
        cmd = [cc, *(arguments or [*CFLAGS, str(SOURCE)]), "-shared", "-o", staged, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FMUError(f"compiling {what} failed ({' '.join(cmd)}):\n{proc.stderr}")
        os.replace(staged, target)
    finally:
        if os.path.exists(staged):
            os.unlink(staged)
