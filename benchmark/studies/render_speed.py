"""Render seconds per scene with a preset's settings and with ``--fast``, and how far the images move.

For every scene of the preset, one pose (the first of the preset's poses, both
cameras) is rendered in this process with the preset's settings and with
:data:`datagen.render.FAST_LIGHT_PATHS` on top, from the same seed. Printed and
written per scene and camera: seconds each way, their ratio, the PSNR between the
two images and the mean level difference in 8-bit units (light-path limits take
indirect light away: interiors get darker). Render noise (two seeds) and geometry
of ``--fast`` are measured by ``benchmark/studies/render_noise.py --fast``.

``--levers SCENE`` instead renders that scene's first pose once per lever, each on
its own on top of the reference settings (persistent data, no light tree, the
bounce limits, adaptive sampling, no OIDN, noise textures capped at 4 octaves),
to show where the time goes.

Usage::

    python -m benchmark.studies.render_speed --preset paper --out results/render_speed.csv
    python -m benchmark.studies.render_speed --preset paper --levers room --out results/render_levers.csv
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

import jdr
from datagen.render import FAST_LIGHT_PATHS


def measure(preset: str, scene: str) -> list[dict]:
    """One scene's views rendered with and without ``--fast``: seconds and PSNR of each against the other."""
    from blender_scenes import _kit, load, scene_stream
    from datagen.presets import PRESETS, frames_of as _frames_of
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


#: One lever at a time: Cycles attributes set after ``Renderer.configure`` (or the name of a special case).
LEVERS = {
    "reference": {},
    "persistent_data": "persistent_data",
    "no_light_tree": {"use_light_tree": False},
    "bounce_limits": {k: v for k, v in FAST_LIGHT_PATHS.items() if "bounces" in k or "caustics" in k},
    "adaptive_sampling": {"use_adaptive_sampling": True, "adaptive_threshold": 0.02, "adaptive_min_samples": 8},
    "no_denoise": "no_denoise",
    "texture_octaves_4": "texture_octaves_4",
}


def levers(preset: str, scene: str) -> list[dict]:
    """Seconds of the scene's first pose (both cameras, two poses for persistent data) per lever."""
    from blender_scenes import _kit, load, scene_stream
    from datagen.presets import PRESETS, frames_of as _frames_of
    from datagen.render import Renderer

    base = PRESETS[preset]
    rows = []
    original = _kit.noise_material
    for name, lever in LEVERS.items():
        settings = replace(base.render, denoise=False) if lever == "no_denoise" else base.render
        if lever == "texture_octaves_4":
            _kit.noise_material = lambda n, a, b, scale=8.0, detail=8.0, roughness=0.6: original(
                n, a, b, scale, min(detail, 4.0), roughness)
        try:
            renderer = Renderer(settings)
            setup = load(scene).build(np.random.default_rng([settings.seed, scene_stream(scene) + 2]),
                                      _frames_of(base.frames, scene))
            renderer.configure()
        finally:
            _kit.noise_material = original
        cycles = renderer.bpy.context.scene.cycles
        if lever == "persistent_data":
            renderer.bpy.context.scene.render.use_persistent_data = True
        elif isinstance(lever, dict):
            for attribute, value in lever.items():
                setattr(cycles, attribute, value)
        poses = 2 if name in ("reference", "persistent_data") else 1
        seconds = 0.0
        with tempfile.TemporaryDirectory() as tmp:
            for pose in setup.poses[:poses]:
                _kit.look_at(renderer.camera, pose)
                for index, kind in enumerate(("fisheye", "perspective")):
                    renderer.set_fisheye() if kind == "fisheye" else renderer.set_pinhole()
                    renderer.set_depth_of_field(setup.focus_distance, setup.aperture_fstop)
                    seconds += renderer.render(Path(tmp) / f"{kind}.png", seed=settings.seed + index)
        rows.append(dict(preset=preset, scene=scene, lever=name, poses=poses, seconds=round(seconds, 2),
                         per_pose_s=round(seconds / poses, 2)))
        print(" ".join(f"{k}={v}" for k, v in rows[-1].items()), flush=True)
    reference = rows[0]["per_pose_s"]
    for row in rows:
        row["ratio"] = round(row["per_pose_s"] / reference, 3)
    return rows


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    from datagen.presets import PRESETS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--scenes", help="comma-separated (default: the preset's)")
    parser.add_argument("--levers", metavar="SCENE", help="time each lever on its own on this scene")
    parser.add_argument("--out", help="CSV to write")
    args = parser.parse_args(argv)
    scenes = args.scenes.split(",") if args.scenes else PRESETS[args.preset].scenes
    rows = []
    if args.levers:
        rows = levers(args.preset, args.levers)
    for scene in [] if args.levers else scenes:
        rows += measure(args.preset, scene)
        for row in rows[-2:]:
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    if not args.levers:
        total = {k: sum(r[k] for r in rows) for k in ("reference_s", "fast_s")}
        print(f"one pose of every scene: {total['reference_s']:.1f} s -> {total['fast_s']:.1f} s "
              f"({total['fast_s'] / total['reference_s']:.2f}x)")
    if args.out:
        from benchmark.studies._study import write_rows

        write_rows(args.out, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
