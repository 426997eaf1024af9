"""Training-data throughput: train-preset renders per minute, loader patches per second, and what the views hold.

Three measurements, each in its own process so its time and peak memory are its own:

- **render**: ``jdr render --preset train --views N`` as a whole process (start-up,
  scene builds, both cameras, the EXRs, the maps) at each ``--sizes`` px, with and
  without ``--lens-random``; pairs per minute and the minutes 1,000 pairs would take.
  Beside each, the ``hql`` baseline (:func:`hql_seconds`: the median of 5 calls on a
  512 px York-sized frame, in a fresh process) so that machines can be compared:
  ``pairs_per_hql`` is pairs per minute times the baseline's seconds.
- **loader**: :class:`jdr.learn.data.Patches` of 128 x 128 through a PyTorch
  ``DataLoader`` (batch 16, :func:`jdr.learn.data.collate`) with 0 and 2 workers,
  over the rendered 256 px dataset; patches per second after a warm-up batch and
  the peak resident memory of the process plus its workers' (the largest worker's
  peak times their number).
- **content**: per view, the share of pinhole pixels on a strong edge (Sobel
  magnitude of the luma above 0.25, per pixel in [0, 1] units) and on a strong
  colour edge (the same on the chroma ``R - G`` or ``B - G``), the clipped and
  black shares, and the mean level; a view "has strong edges" when at least 2 %
  of its pixels are on one. The default preset's hand-built scenes (``data/default``,
  when present) are measured the same way for comparison.

It also writes the gallery (16 random views of the 256 px dataset, fisheye beside
pinhole) to ``docs/_static/train_gallery.png``.

Usage::

    python -m benchmark.studies.train_throughput --views 40 --out results/train_throughput.csv
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def hql_seconds() -> float:
    """Median seconds of 5 ``hql`` rectifications of a 512 px frame, in a fresh process (the speed baseline)."""
    code = """
import time, numpy as np, jdr
from jdr.synthetic import synthetic_pair
fisheye, _, rmap = synthetic_pair(512, 160.0, texture_name="astronaut")
bayer = jdr.cfa.mosaic(fisheye, "RGGB")
jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="hql")
times = []
for _ in range(5):
    start = time.perf_counter()
    jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="hql")
    times.append(time.perf_counter() - start)
print(float(np.median(times)))
"""
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=REPO)
    return float(done.stdout.strip().splitlines()[-1])


def _strong(channel: np.ndarray) -> np.ndarray:
    """Pixels on a strong edge: Sobel magnitude above 0.25 (in [0, 1] units per pixel)."""
    import cv2

    gx, gy = cv2.Sobel(channel, cv2.CV_32F, 1, 0) / 8, cv2.Sobel(channel, cv2.CV_32F, 0, 1) / 8
    return np.hypot(gx, gy) > 0.25 / 4


def render(root: Path, views: int, size: int, lens_random: bool) -> dict:
    """Time ``jdr render --preset train`` into ``root`` as a whole process."""
    command = [str(Path(sys.executable).with_name("jdr")), "render", "--out", str(root), "--preset", "train", "--views", str(views),
               "--size", str(size), "--quiet"] + (["--lens-random"] if lens_random else [])
    baseline = hql_seconds()
    from benchmark.studies._study import run_measured

    seconds, peak, code = run_measured(command, REPO)
    if code:
        raise subprocess.CalledProcessError(code, command)
    per_minute = views / seconds * 60
    return dict(measure="render", size=size, lens_random=lens_random, views=views, workers="",
                seconds=round(seconds, 1), pairs_per_minute=round(per_minute, 2),
                minutes_per_1000=round(1000 / per_minute, 1), patches_per_second="",
                peak_mb=round(peak), hql_seconds=round(baseline, 4),
                pairs_per_hql=round(per_minute * baseline, 4))


def loader(root: Path, workers: int, batches: int = 30) -> dict:
    """Patches per second of a DataLoader over ``root``, in a fresh process (its own peak memory)."""
    code = f"""
import json, resource, time, torch
from jdr.learn.data import Patches, collate
data = Patches({str(root)!r}, patch=128, patches=16 * ({batches} + 1), seed=0)
loader = torch.utils.data.DataLoader(data, batch_size=16, num_workers={workers}, collate_fn=collate)
batches = iter(loader)
next(batches)
start = time.perf_counter()
count = sum(batch["target"].shape[0] for batch in batches)
seconds = time.perf_counter() - start
mine = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
theirs = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(json.dumps(dict(seconds=seconds, count=count, peak_mb=mine + {workers} * theirs)))
"""
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=REPO)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    return dict(measure="loader", size=256, lens_random=False, views="", workers=workers,
                seconds=round(found["seconds"], 2), pairs_per_minute="", minutes_per_1000="",
                patches_per_second=round(found["count"] / found["seconds"], 1), peak_mb=round(found["peak_mb"]),
                hql_seconds="", pairs_per_hql="")


def content(root: Path, label: str) -> dict:
    """The edge, clipping and level statistics of a dataset's pinhole views (the module docstring)."""
    import jdr

    edges, colour_edges, clipped, black, level = [], [], [], [], []
    for scene in sorted(p for p in root.iterdir() if (p / "perspective").is_dir()):
        for path in sorted((scene / "perspective").glob("*.png")):  # the images alone: no map needed
            image = jdr.read_image(path).astype(np.float32)
            luma = image @ np.array([0.299, 0.587, 0.114], np.float32)
            edges.append(_strong(luma).mean())
            colour_edges.append((_strong(image[..., 0] - image[..., 1])
                                 | _strong(image[..., 2] - image[..., 1])).mean())
            clipped.append((image.max(axis=-1) >= 254 / 255).mean())
            black.append((image.max(axis=-1) <= 2 / 255).mean())
            level.append(image.mean())
    edges, colour_edges = np.array(edges), np.array(colour_edges)
    return dict(measure="content", dataset=label, views=len(edges),
                share_strong_edges=round(float((edges >= 0.02).mean()), 3),
                share_strong_colour_edges=round(float((colour_edges >= 0.02).mean()), 3),
                median_edge_pixels=round(float(np.median(edges)), 4),
                median_colour_edge_pixels=round(float(np.median(colour_edges)), 4),
                mean_clipped=round(float(np.mean(clipped)), 4), mean_black=round(float(np.mean(black)), 4),
                mean_level=round(float(np.mean(level)), 3))


def gallery(root: Path, out: Path, count: int = 16, seed: int = 0) -> Path:
    """``count`` random pairs of ``root`` (fisheye left, pinhole right, 128 px each) as a 4-column PNG."""
    import cv2

    from jdr.datasets import PairedDataset
    from jdr.files import atomic_path

    data = PairedDataset(root)
    pairs = [(s, f) for s in data.scenes for f in data.frames(s)]
    chosen = np.random.default_rng(seed).choice(len(pairs), size=min(count, len(pairs)), replace=False)
    tiles = []
    for index in sorted(chosen):
        images = [cv2.resize(cv2.imread(str(p)), (128, 128), interpolation=cv2.INTER_AREA)
                  for p in data.paths(*pairs[index])]
        tiles.append(np.hstack(images + [np.full((128, 4, 3), 255, np.uint8)]))
    while len(tiles) % 4:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.vstack([np.hstack(tiles[r:r + 4]), np.full((4, tiles[0].shape[1] * 4, 3), 255, np.uint8)])
            for r in range(0, len(tiles), 4)]
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        cv2.imwrite(str(Path(tmp).with_suffix(".png")), np.vstack(rows), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        os.replace(Path(tmp).with_suffix(".png"), tmp)
    return out


def _key(row: dict) -> tuple:
    return (row["measure"], int(row["size"]), row["workers"] if row["measure"] == "loader" else row["lens_random"])


def _done_rows(work: Path) -> dict:
    """The measurements a previous run in ``work`` finished (``rows.jsonl``): a re-run does only the rest."""
    path = work / "rows.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []
    return {_key(r): r for r in rows}


def _measure(work: Path, done: dict, key: tuple, measure) -> None:
    if key in done:
        print(f"kept {done[key]}", flush=True)
        return
    row = measure()
    done[key] = row
    with open(work / "rows.jsonl", "a") as handle:
        handle.write(json.dumps(row) + "\n")
    print(row, flush=True)


def main(argv=None) -> int:
    """Render, load and measure (the module docstring); write the two CSVs and the gallery."""
    from benchmark.studies._study import write_rows

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--views", type=int, default=40, help="pairs rendered per setting (default 40)")
    parser.add_argument("--sizes", default="256,512", help="frame sizes in px (default 256,512)")
    parser.add_argument("--out", default="results/train_throughput.csv")
    parser.add_argument("--content-out", default="results/train_content.csv")
    parser.add_argument("--gallery", default="docs/_static/train_gallery.png")
    parser.add_argument("--work", help="folder for the renders and the finished measurements (a re-run with the "
                        "same folder measures only what is missing; default: a temporary one)")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    content_rows = []
    with tempfile.TemporaryDirectory() as scratch:
        work = Path(args.work or scratch)
        work.mkdir(parents=True, exist_ok=True)
        done = _done_rows(work)
        for size in sizes:
            for lens_random in (False, True):
                views = args.views if size <= 256 else max(4, args.views // 4)
                root = work / f"train{size}{'_lens' if lens_random else ''}"
                _measure(work, done, ("render", size, lens_random), partial(render, root, views, size, lens_random))
        first = work / f"train{sizes[0]}"
        for workers in (0, 2):
            _measure(work, done, ("loader", 256, workers), partial(loader, first, workers))
        # the pinhole views of --lens-random are those of the one-lens run: the lens is drawn apart from the scene
        for label, root in (("train", first), ("default (hand-built scenes)", REPO / "data" / "default")):
            if root.is_dir():
                content_rows.append(content(root, label))
                print(content_rows[-1], flush=True)
        print(f"wrote {gallery(first, REPO / args.gallery)}")
        rows = list(done.values())
    write_rows(args.out, rows)
    write_rows(args.content_out, content_rows)
    print(f"wrote {args.out} and {args.content_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
