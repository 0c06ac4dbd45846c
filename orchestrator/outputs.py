"""Output paths checked before any work starts, and never a file replaced that we did not make.

:func:`check_output_file` is for one result file (``simulate --out``, ``--plot``);
:class:`OutputFolder` is for a folder of results (``reproduce --out``): it records what it
wrote in a manifest, so that a rerun may replace its own files but never a user's file of
the same name. Every problem is a :class:`~swdelay.errors.ConfigurationError` with one
line naming the path.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from orchestrator.durable import sha256_file
from swdelay.errors import ConfigurationError

#: The manifest :class:`OutputFolder` keeps inside the folder.
MANIFEST = ".swdelay-outputs.json"


def _probe_writable(folder: Path, what: str, target: Path) -> None:
    """Create and remove a temporary file in ``folder`` (the only reliable test: ``os.access``
    says yes to root on /proc and knows nothing of read-only mounts' quirks or quotas)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".swdelay-probe-")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        where = "" if target == folder else f": folder {str(folder)!r}"
        raise ConfigurationError(f"{what} {str(target)!r}{where} is not writable "
                                 f"({exc.strerror or exc})") from None


def check_output_file(path, suffixes: tuple[str, ...], *, force: bool = False,
                      what: str = "--out") -> Path:
    """Check that ``path`` can be written as a new result file; return it.

    Parameters
    ----------
    path : path-like
    suffixes : tuple of str
        Allowed extensions, lower case with the dot (``(".parquet", ".csv")``); the
        extension selects the format, so any other one is refused.
    force : bool
        Allow replacing an existing file.
    what : str
        The option named in messages.

    Raises
    ------
    ConfigurationError
        The path is a directory, has another extension, exists (without ``force``), or its
        folder is missing or not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigurationError(f"{what} {str(path)!r}: is a directory; expected a file "
                                 f"name ending in {' or '.join(suffixes)}")
    if path.suffix.lower() not in suffixes:
        raise ConfigurationError(f"{what} {str(path)!r}: extension {path.suffix or '(none)'!r}"
                                 f" does not name a format; use {' or '.join(suffixes)}")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigurationError(f"{what} {str(path)!r}: folder {str(parent)!r} does not exist")
    if path.exists() and not force:
        raise ConfigurationError(f"{what} {str(path)!r}: exists; pass --force to replace it")
    _probe_writable(parent, what, path)
    return path



class OutputFolder:
    """A results folder that records the files it wrote (name -> SHA-256) in a manifest.

    A file may be written when it does not exist, or when the manifest says this class
    wrote it and its content is still what was written. Anything else (a user's own
    ``report.md``, a result edited by hand) is never replaced: :meth:`check` refuses.

    Parameters
    ----------
    folder : path-like
        Created (with its parents) by :meth:`check` if missing.
    what : str
        The option named in messages.
    """

    def __init__(self, folder, what: str = "--out"):
        self.folder = Path(folder)
        self.what = what
        self._manifest = self.folder / MANIFEST
        self._known: dict[str, str] = {}

    def check(self, names) -> None:
        """Create the folder if needed and check that every name in ``names`` may be written.

        Parameters
        ----------
        names : iterable of str
            Paths relative to the folder (``"report.md"``, ``"figures/fig5_U1.png"``).
        """
        folder, what = self.folder, self.what
        if folder.exists() and not folder.is_dir():
            raise ConfigurationError(f"{what} {str(folder)!r}: is a file; expected a folder")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigurationError(f"{what} {str(folder)!r}: cannot create the folder "
                                     f"({exc.strerror or exc})") from None
        _probe_writable(folder, what, folder)
        self._known = self._read_manifest()
        foreign = [name for name in names if not self.may_write(name)]
        if foreign:
            more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
            raise ConfigurationError(
                f"{what} {str(folder)!r}: {foreign[0]!r}{more} exists and was not written by "
                "swdelay; move it away or choose another folder")

    def may_write(self, name: str) -> bool:
        """True when ``name`` is absent, or ours and unchanged since we wrote it."""
        path = self.folder / name
        if not path.exists():
            return True
        if path.is_dir() or name not in self._known:
            return False
        return sha256_file(path) == self._known[name]

    def written(self, name: str) -> Path:
        """Record that ``name`` (relative to the folder) was just written; return its path."""
        path = self.folder / name
        self._known[name] = sha256_file(path)
        tmp = self._manifest.with_suffix(".tmp")
        tmp.write_text(json.dumps(self._known, indent=1, sort_keys=True) + "\n")
        os.replace(tmp, self._manifest)
        return path

    def _read_manifest(self) -> dict[str, str]:
        if not self._manifest.is_file():
            return {}
        try:
            data = json.loads(self._manifest.read_text())
        except (OSError, ValueError):
            return {}
        return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}
