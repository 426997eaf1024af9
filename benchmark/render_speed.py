"""Render seconds per scene with a preset's settings and with ``--fast``, and how far the images move.

For every scene of the preset, one pose (the first of the preset's poses, both
cameras) is rendered in this process with the preset's settings and with
:data:`datagen.render.FAST_LIGHT_PATHS` on top, from the same seed. Printed and
written per scene and camera: seconds each way, their ratio, the PSNR between the
two images and the mean level difference in 8-bit units (light-path limits take
indirect light away: interiors get darker). Render noise (two seeds) and geometry
of ``--fast`` are measured by ``benchmark/render_noise.py --fast``.

Usage::

    python -m benchmark.render_speed --preset paper --out results/render_speed.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

import jdr


def measure(preset: str, scene: str) -> list[dict]:
    from blender_scenes import _kit, load, scene_stream
    from datagen.dataset import PRESETS, _frames_of
    from datagen.render import Renderer

    base = PRESETS[preset]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        images = {}
        for fast in (False, True):
            settings = replace(base.render, fast=fast)
            renderer = Renderer(settings)
            rng = np.random.default_rng([settings.seed, scene_stream(scene) + 2])  # as jdr render builds it
            setup = load(scene).build(rng, _frames_of(base.frames, scene))
            renderer.configure()
            _kit.look_at(renderer.camera, setup.poses[0])
            for index, kind in enumerate(("fisheye", "perspective")):
                renderer.set_fisheye() if kind == "fisheye" else renderer.set_pinhole()
                renderer.set_depth_of_field(setup.focus_distance, setup.aperture_fstop)
                path = Path(tmp) / f"{fast}_{kind}.png"
                seconds = renderer.render(path, seed=settings.seed + index)
                images[fast, kind] = jdr.read_image(path)
                rows.setdefault(kind, dict(preset=preset, scene=scene, camera=kind))[
                    "fast_s" if fast else "reference_s"] = round(seconds, 2)
    for kind, row in rows.items():
        reference, fast = images[False, kind], images[True, kind]
        row.update(ratio=round(row["fast_s"] / row["reference_s"], 3),
                   psnr_fast_vs_reference=round(jdr.metrics.psnr(reference, fast), 2),
                   mean_level_change=round(float(fast.mean() - reference.mean()) * 255, 2))
    return list(rows.values())


def main(argv=None) -> int:
    from datagen.dataset import PRESETS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--scenes", help="comma-separated (default: the preset's)")
    parser.add_argument("--out", help="CSV to write")
    args = parser.parse_args(argv)
    scenes = args.scenes.split(",") if args.scenes else PRESETS[args.preset].scenes
    rows = []
    for scene in scenes:
        rows += measure(args.preset, scene)
        for row in rows[-2:]:
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    total = {k: sum(r[k] for r in rows) for k in ("reference_s", "fast_s")}
    print(f"one pose of every scene: {total['reference_s']:.1f} s -> {total['fast_s']:.1f} s "
          f"({total['fast_s'] / total['reference_s']:.2f}x)")
    if args.out:
        tmp = Path(args.out).with_name(f".{Path(args.out).name}.tmp")
        with open(tmp, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
