"""Compile, lay out, zip and cache an FMU: the step the plant, controller and signal
builders share (:mod:`fmus.build`, :mod:`fmus.controller.fmu`, :mod:`fmus.signal.build`).

A builder supplies what makes its FMU its own (the ``sources/`` files, ``config.h``, the
readme and ``modelDescription.xml``); :func:`package_fmu` compiles the binary and writes
the standard layout (``binaries/``, ``sources/``, ``documentation/``), and
:func:`write_zip` zips it reproducibly (fixed time stamps, order and modes), through a
temporary file renamed into place with ``os.replace`` so that no reader ever sees a
partial FMU.  :func:`cached_build` serializes concurrent builders of one cached file and
rebuilds a damaged one.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
import uuid
import warnings
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

from fmus.description import build_description_fmi3, build_txt, index_html
from swdelay.errors import ConfigurationError, FMUError

FMI_VERSIONS = (2, 3)
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra",
          "-Wpedantic", "-Werror")
#: Every zip entry gets this time stamp (the zip epoch) and mode 0644.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
#: The ``binaries/`` folder of each FMI version's platform.
PLATFORMS = {2: "linux64", 3: "x86_64-linux"}


def guid_from(content_hash: str) -> str:
    """The GUID (FMI 3: instantiationToken) an FMU's content hash (hex) names."""
    return "{" + str(uuid.UUID(bytes=bytes.fromhex(content_hash)[:16], version=4)) + "}"


def check_fmi_version(fmi_version) -> None:
    """ConfigurationError unless ``fmi_version`` is one of :data:`FMI_VERSIONS`."""
    if fmi_version not in FMI_VERSIONS:
        raise ConfigurationError(f"fmi_version: {fmi_version!r} is not one of {FMI_VERSIONS}")


# ---------------------------------------------------------------------- compile and zip
def compiler() -> str:
    """``$CC`` or gcc; FMUError if it is not on the PATH."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise FMUError(f"C compiler {cc!r} not found; install gcc or set CC to a C99 compiler")
    return cc


def compile_binary(src_dir: Path, out: Path, sources: tuple[str, ...], what: str) -> None:
    """Compile the C ``sources`` in ``src_dir`` (which holds config.h) into ``out``.

    Raises
    ------
    FMUError
        Naming ``what`` and with the compiler's messages, if compilation fails.
    """
    cmd = [compiler(), *CFLAGS, "-I.", *sources, "-o", str(out.resolve()), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=src_dir)
    if proc.returncode != 0:
        raise FMUError(f"compiling {what} failed ({' '.join(cmd)}):\n{proc.stderr}")


def write_zip(root: Path, target: Path) -> None:
    """Zip the tree under ``root`` into ``target`` reproducibly, created with the umask.

    Entries are sorted, stamped ZIP_EPOCH with mode 0644 and deflated, so the same tree
    gives the same bytes.  ``target`` is written through a temporary file in its folder
    (opened with mode 0666 minus the umask) and renamed into place.
    """
    partial = target.parent / f".{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
    fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(p for p in root.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(path.relative_to(root).as_posix(), ZIP_EPOCH)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o100644 << 16
                info.create_system = 3
                zf.writestr(info, path.read_bytes())
        os.replace(partial, target)
    finally:
        if partial.exists():
            partial.unlink()


def package_fmu(target: Path, *, ident: str, fmi_version: int, files: Mapping[str, bytes],
                config_h: str, sources: tuple[str, ...], readme: str, model_description: str,
                what: str) -> None:
    """Compile and zip one FMU into ``target``.

    Parameters
    ----------
    target : Path
        The ``.fmu`` to write (atomically, see :func:`write_zip`).
    ident : str
        The modelIdentifier: the binary is ``binaries/<platform>/<ident>.so``.
    fmi_version : {2, 3}
        FMI 3 FMUs also get ``sources/buildDescription.xml``.
    files : mapping
        ``sources/``: the C files, headers and readme, by name.
    config_h : str
        The generated ``sources/config.h``.
    sources : tuple of str
        The C files of ``files`` to compile (in this order; listed in the build
        description).
    readme : str
        ``documentation/readme.md`` (also rendered to ``index.html``).
    model_description : str
        ``modelDescription.xml``.
    what : str
        The FMU, as the compiler's error message names it ("the plant FMU").
    """
    with tempfile.TemporaryDirectory(prefix="swdelay-build-") as tmp:
        root = Path(tmp)
        src = root / "sources"
        src.mkdir()
        for name, data in files.items():
            (src / name).write_bytes(data)
        (src / "config.h").write_text(config_h, encoding="utf-8")
        binary = root / "binaries" / PLATFORMS[fmi_version] / f"{ident}.so"
        binary.parent.mkdir(parents=True)
        compile_binary(src, binary, sources, what)
        docs = root / "documentation"
        docs.mkdir()
        (docs / "readme.md").write_text(readme, encoding="utf-8")
        (docs / "index.html").write_text(index_html(readme, ident), encoding="utf-8")
        (docs / "build.txt").write_text(build_txt(ident, fmi_version), encoding="utf-8")
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(build_description_fmi3(ident, sources),
                                                      encoding="utf-8")
        (root / "modelDescription.xml").write_text(model_description, encoding="utf-8")
        write_zip(root, target)


# ---------------------------------------------------------------------- the cache
def cache_dir() -> Path:
    """``$SWDELAY_CACHE`` if set, else ``~/.cache/swdelay``; FMUs live in its ``fmus/``."""
    root = os.environ.get("SWDELAY_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "swdelay") / "fmus"


def writable_cache() -> Path:
    """The cache directory, created if needed; ConfigurationError naming it if unusable."""
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise ConfigurationError(f"FMU cache {path}: not writable ({exc.strerror or exc}); "
                                 "set SWDELAY_CACHE to a writable directory") from exc
    return path


@contextlib.contextmanager
def build_lock(path: Path):
    """Serialize builders of one FMU across processes (POSIX advisory lock).

    Correctness does not depend on it (the FMU is renamed into place atomically); it only
    stops concurrent workers from all compiling the same FMU.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: every builder compiles, the last rename wins
        yield
        return
    with open(path.with_suffix(".lock"), "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def intact(path: Path) -> bool:
    """True if ``path`` is a readable zip whose members pass their CRC check."""
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.testzip() is None and "modelDescription.xml" in zf.namelist()
    except (OSError, zipfile.BadZipFile, EOFError, ValueError):
        return False


def cached_build(path: Path, build: Callable[[Path], None]) -> Path:
    """``path`` in the cache, built by ``build(path)`` unless an intact copy is there.

    A damaged cached file is rebuilt, with a RuntimeWarning naming it (its stack level
    points past ``fmus.build.plant_fmu``).  Concurrent callers for one path wait for each
    other (:func:`build_lock`).
    """
    with build_lock(path):
        if path.is_file() and not intact(path):
            warnings.warn(f"cached FMU {path} is damaged; rebuilding it", RuntimeWarning,
                          stacklevel=4)
            path.unlink()
        if not path.is_file():      # another process may have built it meanwhile
            build(path)
    return path


# ---------------------------------------------------------------------- copies out
def made_by_us(path: Path) -> bool:
    """True if ``path`` is an FMU written by these builders (safe to replace)."""
    try:
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:2000]
    except (OSError, KeyError, zipfile.BadZipFile, EOFError, ValueError):
        return False
    return b'generationTool="swdelay fmus/build.py' in head


def refuse_foreign(out: Path, force: bool) -> None:
    """ConfigurationError if ``out`` exists and is not ours, unless ``force``."""
    if out.exists() and not force and not made_by_us(out):
        raise ConfigurationError(f"{out}: exists and is not an FMU written by swdelay; "
                                 "refusing to overwrite it (use --force)")


def copy_out(cached: Path, out: Path) -> Path:
    """Copy a cached FMU to ``out`` atomically (created with the umask); return ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.parent / f".{out.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
    fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as dst, open(cached, "rb") as src:
            shutil.copyfileobj(src, dst)
        os.replace(partial, out)
    finally:
        if partial.exists():
            partial.unlink()
    return out
