"""``report.html``: markdown-it-py rendering with embedded figures, opened in headless
Chromium (every image loads, no console error, a screenshot of the page)."""

import struct

import numpy as np
import pandas as pd
import pytest
from browser import chromium, open_page

from orchestrator import figures
from orchestrator.reproduce.html import render_html, write_html

needs_chromium = pytest.mark.skipif(chromium() is None,
                                    reason="chromium is not installed (Debian package "
                                           "'chromium', installed by .ci/run)")

MARKDOWN = """# Reproduction test

| controller | J |
|---|---|
| U1 | 367.87 |

![fig4_sigma](figures/fig4_sigma.png)

![comparison](figures/comparison.png)
"""


@pytest.fixture(scope="module")
def report_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    t = np.linspace(0, 10, 501)
    df = pd.DataFrame({"time": t, "x[1]": np.exp(-t), "x[2]": -np.exp(-t),
                       "u[1]": np.cos(t), "sigma": (1 + (t // 2) % 3).astype(int)})
    figures.save_figure(figures.sigma_figure(df), folder / "figures", "fig4_sigma")
    figures.save_figure(figures.comparison_figure({"U1": df}, {"paper": {"U1": 368.0}}),
                        folder / "figures", "comparison")
    return folder


def test_html_embeds_every_figure_and_renders_the_table(report_folder):
    page = render_html(MARKDOWN, report_folder)
    assert page.count('src="data:image/png;base64,') == 2
    assert "figures/" not in page                      # nothing left to resolve
    assert "<table>" in page and "<td>367.87</td>" in page
    assert "<title>Reproduction test</title>" in page


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@needs_chromium
def test_report_html_opens_in_chromium_with_every_image_loaded(report_folder, tmp_path):
    path = write_html(MARKDOWN, report_folder, tmp_path / "report.html")
    seen = open_page(path)
    assert len(seen.images) == 2
    assert seen.broken == []
    assert all(img["src"].startswith("data:image/png") for img in seen.images)
    assert seen.errors == []
    assert seen.title == "Reproduction test"
    width, height = _png_size(seen.screenshot)
    assert width > 500 and height > 400
    (tmp_path / "screenshot.png").write_bytes(seen.screenshot)


@needs_chromium
def test_the_browser_check_detects_a_broken_image(report_folder, tmp_path):
    text = MARKDOWN + "\n![missing](figures/not_there.png)\n"
    seen = open_page(write_html(text, report_folder, tmp_path / "report.html"))
    assert len(seen.images) == 3
    assert [img["src"] for img in seen.broken] == ["figures/not_there.png"]
