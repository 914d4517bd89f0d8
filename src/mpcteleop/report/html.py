"""The HTML twin of a Markdown report, with its images, for reading in a browser."""

from __future__ import annotations

from pathlib import Path

import markdown

__all__ = ["write_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.8rem 0; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
th { background: #f3f3f3; }
img { max-width: 100%; display: block; margin: 0.6rem 0; border: 1px solid #eee; }
code { background: #f5f5f5; padding: 0 0.2rem; }
"""


def write_html(md_text: str, path: str | Path, title: str = "mpcteleop report") -> Path:
    """Render ``md_text`` (tables included) to a standalone HTML file at ``path``."""
    body = markdown.markdown(md_text, extensions=["tables"])
    out = Path(path)
    out.write_text(
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{title}</title><style>{_STYLE}</style></head>\n<body>\n{body}\n</body></html>\n",
        encoding="utf-8",
    )
    return out
