"""``report.html``: the Markdown report rendered by markdown-it-py, figures embedded.

Each ``![...](figures/x.png)`` becomes an ``<img>`` whose ``src`` is a ``data:image/png``
URI of the file, so the page is one self-contained file that can be mailed or moved.
"""

from __future__ import annotations

import base64
import html
import mimetypes
from pathlib import Path

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto;
       padding: 0 1rem; line-height: 1.45; color: #222; }}
table {{ border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }}
th, td {{ border: 1px solid #bbb; padding: 0.25rem 0.5rem; text-align: left; }}
th {{ background: #f0f0f0; }}
img {{ max-width: 100%; height: auto; display: block; margin: 0.5rem 0 1.5rem; }}
code {{ background: #f5f5f5; padding: 0 0.2rem; }}
</style>
</head>
<body>
{body}
</body>
</html>
"""


def _data_uri(path: Path) -> str:
    kind = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    return f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def render_html(markdown_text: str, folder) -> str:
    """Render the report to one HTML page, images read from ``folder`` and embedded.

    Parameters
    ----------
    markdown_text : str
        CommonMark with GFM tables.
    folder : path-like
        Folder the image paths are relative to.

    Returns
    -------
    str
        The page. An image file that does not exist keeps its relative path (and shows as
        broken, which the browser test detects).
    """
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(markdown_text)
    folder = Path(folder)
    for token in tokens:
        for child in token.children or ():
            if child.type == "image":
                src = folder / str(child.attrGet("src"))
                if src.is_file():
                    child.attrSet("src", _data_uri(src))
    body = md.renderer.render(tokens, md.options, {})
    first = next((line[2:] for line in markdown_text.splitlines() if line.startswith("# ")),
                 "Report")
    return _PAGE.format(title=html.escape(first), body=body)


def write_html(markdown_text: str, folder, path) -> Path:
    """Write :func:`render_html` to ``path``."""
    path = Path(path)
    path.write_text(render_html(markdown_text, folder), encoding="utf-8")
    return path
