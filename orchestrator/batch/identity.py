"""What a run id says about the code: package version, source digest, FMU identity.

A stored result is reused only when the same code would compute it again, so the run id
(:meth:`orchestrator.batch.spec.RunSpec.payload`) contains

- :func:`code_identity`: ``swdelay.__version__`` and the sha256 of every Python, C, TOML
  and CSV file of the installed packages ``swdelay``, ``controllers``, ``fmus`` and
  ``orchestrator`` (path and content, in sorted order). An edit to a controller, the loop
  or the plant's C code changes every id; a resume then reruns everything;
- :func:`fmu_identity`: the digest of the plant FMU's *content definition* (its C sources
  and headers, the builder, the compiler flags and the dimensions n, m, p), not of the
  ``.fmu`` zip, whose bytes may carry build times. Two machines with the same package build
  FMUs of the same identity; each worker builds (or finds in its own cache) the FMU of
  that identity, so no worker needs the driver's files.

Both are computed once per process. Workers compute them too and refuse a task whose
identities differ from theirs (status ``mismatch``).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from pathlib import Path

from orchestrator.batch.spec import digest_of

#: Packages whose sources enter :func:`code_identity`.
CODE_PACKAGES = ("swdelay", "controllers", "fmus", "orchestrator")

#: File suffixes that can change a result.
CODE_SUFFIXES = (".py", ".c", ".h", ".toml", ".csv")


def _package_dir(name: str) -> Path:
    """The directory Python imports package ``name`` from (without importing it)."""
    spec = importlib.util.find_spec(name)
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def _tree_digest(root: Path, suffixes=CODE_SUFFIXES, prefix: str = "") -> hashlib._Hash:
    h = hashlib.sha256()
    files = sorted(p for p in root.rglob("*") if p.suffix in suffixes and p.is_file()
                   and "__pycache__" not in p.parts)
    for path in files:
        rel = f"{prefix}{path.relative_to(root).as_posix()}"
        h.update(rel.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return h


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """``swdelay.__version__`` (``0+unknown`` from a source tree that is not installed)."""
    import swdelay

    return swdelay.__version__


@functools.lru_cache(maxsize=1)
def code_sha256() -> str:
    """sha256 over the sources of :data:`CODE_PACKAGES` as imported by this process."""
    h = hashlib.sha256(b"swdelay-code/1\0")
    for name in CODE_PACKAGES:
        h.update(_tree_digest(_package_dir(name), prefix=f"{name}/").digest())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_identity() -> dict:
    """``{"version": package_version(), "sha256": code_sha256()}`` (part of every run id).

    One dict per process, shared by every task: do not modify it.
    """
    return {"version": package_version(), "sha256": code_sha256()}


@functools.lru_cache(maxsize=16)
def fmu_identity(dims: tuple[int, int, int]) -> str:
    """Digest of the plant FMU's content definition for dimensions (n, m, p).

    Sources, headers and the builder module of ``fmus`` plus its compiler flags and the
    dimensions; independent of the ``.fmu`` zip bytes and of where the file lives.
    """
    import fmus.build as build

    sources = _tree_digest(_package_dir("fmus"), suffixes=(".c", ".h", ".py")).hexdigest()
    return digest_of({"model": "swdelay_plant", "dims": [int(d) for d in dims],
                      "sources": sources, "cflags": list(getattr(build, "CFLAGS", ()))})
