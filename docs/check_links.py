"""Offline link check of the built HTML: every local ``href`` / ``src`` names a file that exists,
and every ``#fragment`` an ``id`` in its page. External links are listed, not fetched (the build
machines have no network); ``make docs`` fails on the first broken local link.

Usage: ``python docs/check_links.py docs/_build/html``.
"""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

__all__ = ["broken_links", "main"]


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids, self.links = set(), []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("id", "name"):
            if attrs.get(key):
                self.ids.add(attrs[key])
        for key in ("href", "src"):
            if attrs.get(key) and not (tag == "link" and attrs.get("rel") in ("preconnect", "dns-prefetch")):
                self.links.append(attrs[key])


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def broken_links(root: Path) -> tuple[list[str], set[str]]:
    """The broken local links under ``root`` (``page: link``) and the external addresses."""
    # _static holds the theme's page templates, not pages
    pages = {p: _parse(p) for p in root.rglob("*.html") if p.relative_to(root).parts[0] not in ("_static", "_sources")}
    broken, external = [], set()
    for path, page in pages.items():
        for link in page.links:
            parts = urlsplit(link)
            if parts.scheme in ("http", "https", "mailto", "data", "javascript") or link.startswith("//"):
                if parts.scheme in ("http", "https") or link.startswith("//"):
                    external.add(link)
                continue
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{path.relative_to(root)}: {link} (no such file)")
                continue
            if parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    broken.append(f"{path.relative_to(root)}: {link} (no anchor '{parts.fragment}')")
    return broken, external


def main(argv: list[str] | None = None) -> int:
    root = Path((argv or sys.argv[1:] or ["docs/_build/html"])[0])
    if not (root / "index.html").exists():
        print(f"{root}: no index.html (build the docs first)", file=sys.stderr)
        return 2
    broken, external = broken_links(root)
    for line in broken:
        print(line, file=sys.stderr)
    print(f"{len(list(root.glob('**/*.html')))} files: {len(broken)} broken local links; "
          f"{len(external)} external addresses (not fetched: no network)")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
