"""MkDocs hook: the changelog page shows the repository's CHANGELOG.md, the one file the history is kept in."""

from __future__ import annotations

from pathlib import Path

CHANGELOG = Path(__file__).resolve().parent.parent / "CHANGELOG.md"


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    """The changelog page's text is CHANGELOG.md's; every other page is left as it is."""
    if page.file.src_uri == "changelog.md":
        return CHANGELOG.read_text()
    return markdown
