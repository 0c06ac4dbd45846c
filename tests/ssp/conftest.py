"""Fixtures of the SSP tests: a private cache for every FMU they build."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    old = os.environ.get("SWDELAY_CACHE")
    os.environ["SWDELAY_CACHE"] = str(tmp_path_factory.mktemp("swdelay-cache"))
    yield Path(os.environ["SWDELAY_CACHE"])
    if old is None:
        os.environ.pop("SWDELAY_CACHE", None)
    else:
        os.environ["SWDELAY_CACHE"] = old
