"""Run the code blocks of Markdown pages as written, each page in a fresh empty folder.

``make docs`` runs every tutorial and the quick start with it, and the suite runs the README's
blocks (``tests/test_docs.py``), so a command in the documentation that stops working fails CI.

- a ```` ```sh ```` block runs in bash (``set -euo pipefail``), a ```` ```python ```` block in this
  interpreter; both in the page's folder, one after another, so later blocks see earlier files;
- a Python block whose first line is ``# file: NAME`` is written to ``NAME`` instead of run;
- a block right after ``<!-- skip: REASON -->`` is not run (it needs a cluster, or hours);
- a block that reads ``../shared/york`` is skipped, with the reason printed, when the York dataset
  is not on this machine (``$JDR_YORK`` or ``../shared/york`` beside the repository).

Usage: ``python docs/run_blocks.py [--out DIR] PAGE.md...``; exit status 1 names the failing block.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Block", "blocks", "run_page", "main"]

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"(?P<skip><!-- skip: (?P<reason>[^>]*?) -->\n)?^```(?P<lang>\w+)\n(?P<code>.*?)^```$",
                   re.M | re.S)
BLOCK_TIMEOUT_S = 900


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    lang: str
    code: str
    line: int
    skip: str | None


def blocks(text: str) -> list[Block]:
    """The ``sh`` and ``python`` blocks of a Markdown text, in order."""
    found = []
    for match in FENCE.finditer(text):
        if match["lang"] in ("sh", "python"):
            found.append(Block(match["lang"], match["code"], text.count("\n", 0, match.start("code")),
                               match["reason"]))
    return found


def york_dir() -> Path | None:
    for candidate in (os.environ.get("JDR_YORK"), ROOT.parent / "shared" / "york"):
        if candidate and Path(candidate).is_dir():
            return Path(candidate).resolve()
    return None


def run_page(page: Path, work: Path) -> list[str]:
    """Run one page's blocks in ``work`` (made empty first); returns one line per block."""
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    york = york_dir()
    shared = work.parent / "shared"
    if york is not None and not (shared / "york").exists():
        shared.mkdir(exist_ok=True)
        (shared / "york").symlink_to(york)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=str(work))
    report = []
    for block in blocks(page.read_text()):
        where = f"{page.relative_to(ROOT) if page.is_relative_to(ROOT) else page}:{block.line + 1}"
        if block.skip:
            report.append(f"{where}: skipped ({block.skip})")
            continue
        if "../shared/york" in block.code and york is None:
            report.append(f"{where}: skipped (no York dataset on this machine)")
            continue
        first = block.code.splitlines()[0] if block.code.strip() else ""
        if block.lang == "python" and first.startswith("# file: "):
            (work / first.removeprefix("# file: ").strip()).write_text(block.code)
            report.append(f"{where}: wrote {first.removeprefix('# file: ').strip()}")
            continue
        argv = (["bash", "-euo", "pipefail", "-c", block.code] if block.lang == "sh"
                else [sys.executable, "-c", block.code])
        start = time.perf_counter()
        done = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S)
        seconds = time.perf_counter() - start
        if done.returncode != 0:
            tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-15:])
            raise RuntimeError(f"{where}: the {block.lang} block failed (exit {done.returncode}):\n{tail}")
        report.append(f"{where}: ran in {seconds:.1f} s")
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "_build" / "run-blocks",
                        help="where each page gets its folder")
    args = parser.parse_args(argv)
    for page in args.pages:
        try:
            for line in run_page(page.resolve(), args.out / page.stem):
                print(line, flush=True)
        except RuntimeError as error:
            print(error, file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
