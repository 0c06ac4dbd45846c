"""What a run depends on in its process: library versions and BLAS threads.

:func:`package_versions` goes into every result's metadata; :func:`one_blas_thread`
wraps in-process loops (small kernels are slow on a multithreaded BLAS under load).
"""

from __future__ import annotations

import functools
import importlib.metadata
import platform


def package_versions() -> dict[str, str]:
    """Versions of swdelay and the libraries a result depends on (a fresh copy)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    """Looked up once per process: importlib.metadata costs milliseconds per run."""
    out = {"python": platform.python_version()}
    for name in ("swdelay", "fmpy", "numpy", "scipy", "pandas"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


_BLAS: list = []      # the process's threadpoolctl controller, scanned once


def one_blas_thread():
    """Context that limits the loaded BLAS libraries to one thread (threadpoolctl).

    The controllers' kernels are small; a multithreaded OpenBLAS is much slower on them on
    a loaded machine (``benchmarks/README.md``). The libraries are scanned once per
    process (a scan costs milliseconds); a no-op when every BLAS pool already has one
    thread (``OPENBLAS_NUM_THREADS=1``, the batch workers) or without threadpoolctl.
    """
    import contextlib

    if not _BLAS:
        try:
            from threadpoolctl import ThreadpoolController

            _BLAS.append(ThreadpoolController().select(user_api="blas"))
        except Exception:  # noqa: BLE001 - threadpoolctl missing or failing: leave BLAS be
            _BLAS.append(None)
    blas = _BLAS[0]
    if blas is None or all(lib.num_threads <= 1 for lib in blas.lib_controllers):
        return contextlib.nullcontext()
    return blas.limit(limits=1)
