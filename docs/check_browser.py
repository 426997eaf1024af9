"""Open pages in a real headless browser and say what a reader gets (Debian's Chromium, driven by
Playwright; nothing is downloaded): console errors, images that did not load, and whether a
screenshot of the page is blank.

``make docs`` checks the documentation's front page and the gallery with it; the suite checks a
``jdr report`` (``tests/benchmark/test_report_browser.py``).

Usage: ``python docs/check_browser.py PAGE.html... [--screenshot DIR]``; exit status 1 on a finding.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["PageCheck", "browser_path", "check_pages", "main"]

#: Chromium's flags for a closed network (no background connections, no first-run, no sandbox as root).
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@dataclass
class PageCheck:
    """What a reader of one page got."""

    page: Path
    console_errors: list[str] = field(default_factory=list)
    broken_images: list[str] = field(default_factory=list)
    images: int = 0
    distinct_colours: int = 0
    screenshot: Path | None = None

    @property
    def ok(self) -> bool:
        return not self.console_errors and not self.broken_images and self.distinct_colours > 16

    def summary(self) -> str:
        state = "ok" if self.ok else "FAILED"
        parts = [f"{self.images} images loaded", f"{self.distinct_colours} colours in the screenshot"]
        parts += [f"console error: {e}" for e in self.console_errors]
        parts += [f"image not loaded: {s}" for s in self.broken_images]
        return f"{self.page}: {state}: " + "; ".join(parts)


def browser_path() -> str | None:
    """The system's Chromium (``$JDR_CHROMIUM``, else ``chromium`` on the PATH), or ``None``."""
    found = os.environ.get("JDR_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    return found if found and Path(found).exists() else None


def check_pages(pages, *, screenshots: Path | None = None, width: int = 1280, height: int = 900) -> list[PageCheck]:
    """Load each page from disk in headless Chromium, scroll through it, and check it."""
    import numpy as np
    from PIL import Image
    from playwright.sync_api import sync_playwright

    executable = browser_path()
    if executable is None:
        raise RuntimeError("no Chromium found: install Debian's chromium package (apt-get install chromium) "
                           "or set JDR_CHROMIUM")
    results = []
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as driver:
        browser = driver.chromium.launch_persistent_context(profile, executable_path=executable, args=CHROMIUM_ARGS,
                                                            viewport={"width": width, "height": height})
        try:
            for page_path in map(Path, pages):
                check = PageCheck(page_path)
                page = browser.new_page()
                page.on("console", lambda msg, c=check: msg.type == "error" and c.console_errors.append(msg.text))
                page.on("pageerror", lambda exc, c=check: c.console_errors.append(str(exc)))
                page.goto(page_path.resolve().as_uri(), wait_until="load")
                # lazy images load only when scrolled to
                page.evaluate("async () => { for (let y = 0; y < document.body.scrollHeight; y += 600) "
                              "{ window.scrollTo(0, y); await new Promise(r => setTimeout(r, 30)); } "
                              "window.scrollTo(0, 0); }")
                page.wait_for_load_state("load")
                images = page.evaluate("() => Array.from(document.images).map(i => [i.currentSrc || i.src, "
                                       "i.complete && i.naturalWidth > 0])")
                check.images = sum(1 for _, ok in images if ok)
                check.broken_images = [src for src, ok in images if not ok]
                shot = Path(tempfile.mkstemp(suffix=".png")[1]) if screenshots is None else \
                    screenshots / f"{page_path.parent.name}_{page_path.stem}.png"
                shot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(shot), full_page=False)
                pixels = np.asarray(Image.open(shot).convert("RGB")).reshape(-1, 3)
                check.distinct_colours = len(np.unique(pixels, axis=0))
                check.screenshot = shot if screenshots is not None else None
                if screenshots is None:
                    shot.unlink()
                page.close()
                results.append(check)
        finally:
            browser.close()
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="+", type=Path)
    parser.add_argument("--screenshot", type=Path, help="keep a screenshot of each page in this folder")
    args = parser.parse_args(argv)
    missing = [p for p in args.pages if not p.is_file()]
    if missing:
        print(f"{missing[0]}: no such page", file=sys.stderr)
        return 2
    if browser_path() is None and not os.environ.get("JDR_REQUIRE_BROWSER"):
        print("browser check skipped: no Chromium on this machine (Debian: apt-get install chromium; CI installs "
              "it and sets JDR_REQUIRE_BROWSER)")
        return 0
    try:
        checks = check_pages(args.pages, screenshots=args.screenshot)
    except RuntimeError as error:
        print(error, file=sys.stderr)
        return 2
    for check in checks:
        print(check.summary())
    return 0 if all(c.ok for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
