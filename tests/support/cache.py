"""The private cache of a test folder: ``from support.cache import private_cache`` in its
conftest points ``$SWDELAY_CACHE`` at a fresh directory for the session, so the folder's
tests never build into, or count, the user's cache (each folder that imports it gets a
directory of its own)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """Point the FMU and library caches at a fresh directory for the whole session."""
    old = os.environ.get("SWDELAY_CACHE")
    os.environ["SWDELAY_CACHE"] = str(tmp_path_factory.mktemp("swdelay-cache"))
    yield Path(os.environ["SWDELAY_CACHE"])
    if old is None:
        os.environ.pop("SWDELAY_CACHE", None)
    else:
        os.environ["SWDELAY_CACHE"] = old
