"""How the cost of rendering and benching grows: wall time against workers, and render time against size.

Three measurements, each in fresh temporary folders, one at a time (each takes
every core it is given):

- **render**: 10 views (``default`` preset settings: 256 px, 64 spp + OIDN; scene
  ``box``, 5 poses, no boards) rendered serially with 1 thread, serially with all
  cores (Blender's default), and through ``--dask local:N`` (N processes of
  cores / N threads). Wall time includes starting Blender or the cluster; the
  sha256 of every file is compared with the first configuration's.
- **bench**: 40 rows (``bilinear, menon2007, nlm, joint`` x sigma 5, 15 x the
  first frame of each scene of ``--data``) with ``--workers 1``, ``--workers N``
  and ``--dask local:N``; the rows are compared with the first configuration's.
- **size**: one pose of ``box`` (fisheye and pinhole) at the ``paper`` settings
  (32 spp + OIDN) at 256, 512 and 1024 px: seconds a view and microseconds a pixel.

Writes one CSV row per measurement (``--out``) and prints a Markdown table.

Usage::

    python -m benchmark.studies.scaling --data data/default --out results/scaling.csv
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]  # benchmark/studies/scaling.py -> the repository


def _jdr(*args: str) -> float:
    """Run ``jdr ARGS`` in a fresh process; return its wall time."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "jdr.cli", *args], cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def _hashes(root: Path) -> dict[str, str]:
    import json

    files = json.loads((root / "manifest.json").read_text())["files"]
    return {rel: (e["sha256"], (e.get("linear") or {}).get("sha256")) for rel, e in files.items()}


def render_scaling(workers: int) -> list[dict]:
    """Rendering 10 views serially, with all threads and on ``local:workers``: seconds and whether the files agree."""
    rows, reference = [], None
    configs = [("serial, 1 thread", ["--threads", "1"]), (f"serial, {os.cpu_count()} threads", []),
               (f"dask local:{workers} ({workers} processes x {max(1, (os.cpu_count() or 1) // workers)} thread)",
                ["--dask", f"local:{workers}"])]
    for label, extra in configs:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "d"
            seconds = _jdr("render", "--out", str(out), "--preset", "default", "--scenes", "box", "--frames", "5",
                           "--boards", "0", "--quiet", *extra)
            hashes = _hashes(out)
        reference = reference or hashes
        rows.append(dict(task="render 10 views (256 px, 64 spp + OIDN)", config=label, seconds=round(seconds, 1),
                         per_item_s=round(seconds / 10, 2), identical=hashes == reference))
    return rows


def bench_scaling(data: str, workers: int, *, methods: str = "bilinear,menon2007,nlm,joint") -> list[dict]:
    """Benchmarking with 1 worker, ``workers`` and on ``local:workers``: seconds and whether the rows agree."""
    from benchmark.bench import KEY, read_results

    rows, reference = [], None
    common = ["bench", "--data", data, "--methods", methods, "--sigmas", "5,15",
              "--max-frames", "1", "--quiet"]
    for label, extra in (("--workers 1", []), (f"--workers {workers}", ["--workers", str(workers)]),
                         (f"--dask local:{workers}", ["--dask", f"local:{workers}"])):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "bench.csv"
            seconds = _jdr(*common, "--out", str(out), *extra)
            result = {tuple(r[k] for k in KEY): (r["status"], r["psnr"], r["ssim"]) for r in read_results(out)}
        reference = reference or result
        rows.append(dict(task=f"bench {len(result)} rows", config=label, seconds=round(seconds, 1),
                         per_item_s=round(seconds / len(result), 2), identical=result == reference))
    return rows


def size_scaling(sizes=(256, 512, 1024)) -> list[dict]:
    """One view rendered at each of ``sizes``: seconds and microseconds a pixel."""
    rows = []
    for size in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "d"
            _jdr("render", "--out", str(out), "--preset", "paper", "--scenes", "box", "--frames", "1",
                 "--boards", "0", "--size", str(size), "--quiet")
            import json

            files = json.loads((out / "manifest.json").read_text())["files"]
        seconds = [e["seconds"] for e in files.values()]
        per_view = sum(seconds) / len(seconds)
        rows.append(dict(task="render one view (paper: 32 spp + OIDN, box)", config=f"{size} x {size} px",
                         seconds=round(per_view, 2), per_item_s=round(per_view / size ** 2 * 1e6, 2),
                         identical=""))
    return rows


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a rendered, calibrated dataset for the bench measurement")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--what", default="render,bench,size")
    parser.add_argument("--out", help="CSV to write")
    args = parser.parse_args(argv)
    what = args.what.split(",")
    rows = []
    if "render" in what:
        rows += render_scaling(args.workers)
    if "bench" in what:
        if not args.data:
            parser.error("--data is needed for the bench measurement")
        rows += bench_scaling(args.data, args.workers)
    if "size" in what:
        rows += size_scaling()
    columns = ["task", "config", "seconds", "per_item_s", "identical"]
    print("| task | configuration | wall s | s per item (size: us per px) | same output |")
    print("|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(row[c]) for c in columns) + " |")
    if args.out:
        from benchmark.studies._study import write_rows

        write_rows(args.out, [{**{c: row[c] for c in columns}, "cpus": os.cpu_count()} for row in rows])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
