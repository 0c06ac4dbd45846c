"""The worked example of ``docs/controllers.md`` installed as a plug-in distribution.

``plugin_site`` (module scope) is a directory holding the distribution ``mypkg`` (its
``mypkg/laws.py`` is the example's code block, its ``*.dist-info`` declares the entry
point ``mylaw`` in ``swdelay.controllers``); ``plugin_installed`` puts it on ``sys.path``
for one test and forgets the imported ``mypkg`` afterwards. The root ``conftest.py``
loads this module as a plug-in, so every test folder has both fixtures.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "controllers.md"


def example_code() -> str:
    """The ```python block after the ``<!-- example: mypkg/laws.py -->`` marker."""
    match = re.search(r"<!-- example: mypkg/laws.py -->\s*```python\n(.*?)```",
                      DOC.read_text(), re.S)
    assert match, "docs/controllers.md lost its example block"
    return match.group(1)


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    """A directory holding the installed distribution ``mypkg`` with entry point ``mylaw``."""
    root = tmp_path_factory.mktemp("site")
    pkg = root / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "laws.py").write_text(example_code())
    info = root / "mypkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mypkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[swdelay.controllers]\nmylaw = mypkg.laws:CurrentModePredictor\n")
    return root


@pytest.fixture
def plugin_installed(plugin_site, monkeypatch):
    """``plugin_site`` on ``sys.path`` for one test."""
    monkeypatch.syspath_prepend(str(plugin_site))
    yield plugin_site
    for name in [m for m in sys.modules if m == "mypkg" or m.startswith("mypkg.")]:
        del sys.modules[name]
