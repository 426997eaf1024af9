"""What rendering a lens through a resampled master view costs, against a direct Blender render of it.

A lens no Blender camera renders exactly (a calibration's Kannala-Brandt or
Scaramuzza lens, off-centre, fx != fy, or a polynomial fit worse than 0.1 px)
renders through an equidistant master view resampled through the lens
(:mod:`datagen.twin`). To price that, lenses that Blender *does* render exactly
are rendered both ways (``jdr render --twin auto`` and ``--twin resampled``) on
the same scenes, poses and seeds, in this process one after the other:

- seconds per fisheye view (Cycles, then the resampling; the manifest's
  ``seconds`` is Cycles alone), and their ratio;
- PSNR of each against a direct render at 8 times the samples (the reference),
  over the pixels the lens images: the direct render's gap is its render noise,
  the resampled one's adds what the resampling costs;
- each one's residual shift against its pinhole view (phase correlation of the
  fisheye remapped by the lens's exact map, as the suite's twin test).

``--no-dof`` renders without the scenes' depth of field (the datasets keep it):
Cycles' depth of field for a panoramic camera is not the same blur for the
direct camera and for the master, so with it the PSNR gap mixes two things.

Usage (the numbers in ``results/twin_resampling.csv``)::

    python -m benchmark.studies.twin_resampling --size 320x240 --samples 16 --out results/twin_resampling.csv
    python -m benchmark.studies.twin_resampling --size 320x240 --samples 16 --no-dof --out results/twin_resampling_no_dof.csv
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

LENSES = ("equisolid", "equidistant", "polynomial:0,-0.0785398,0.0001,0,0")


def _grey(image):
    return cv2.cvtColor(image.astype(np.float32), cv2.COLOR_RGB2GRAY).astype(np.float64)


def measure(spec: str, size: str, samples: int, scenes: list[str], root: Path, *, no_dof: bool = False) -> list[dict]:
    """A lens rendered through its twin and through the resampled master against an 8x-sample reference."""
    import jdr
    from datagen.dataset import render_dataset
    from jdr.cameras import lens_from_dict
    from jdr.maps import lens_map

    rows, images = [], {}
    for twin, spp in (("reference", 8 * samples), ("auto", samples), ("resampled", samples)):
        out = root / f"{spec.split(':')[0]}_{twin}"
        start = time.perf_counter()
        render_dataset(out, preset="tiny", scenes=scenes, size=size, lens=spec, boards=0, samples=spp,
                       progress=False, twin="auto" if twin == "reference" else twin, linear=False)
        wall = time.perf_counter() - start
        manifest = json.loads((out / "manifest.json").read_text())
        settings = manifest["settings"]
        lens = lens_from_dict(settings["lens"])
        rmap = lens_map(lens)
        for scene in scenes:
            fisheye = jdr.read_image(out / scene / "fisheye" / "0001.png")
            pinhole = jdr.read_image(out / scene / "perspective" / "0001.png")
            remapped = np.clip(jdr.maps.remap(fisheye, rmap.map_x, rmap.map_y, interpolation="cubic"), 0, 1)
            h, w = pinhole.shape[:2]
            (dx, dy), _ = cv2.phaseCorrelate(_grey(remapped), _grey(pinhole), cv2.createHanningWindow((w, h),
                                                                                                      cv2.CV_64F))
            images[(twin, scene)] = fisheye
            rows.append(dict(lens=spec, twin=twin, camera=settings["lens_twin"]["camera"], scene=scene, size=size,
                             depth_of_field=not no_dof,
                             samples=spp, master_size=(settings.get("master") or {}).get("size", ""),
                             cycles_seconds=manifest["files"][f"{scene}/fisheye/0001.png"]["seconds"],
                             run_wall_seconds=round(wall, 2), residual_px=round(float(np.hypot(dx, dy)), 4)))
    from datagen.twin import off_axis_angle

    v, u = np.mgrid[0:lens.height, 0:lens.width].astype(np.float64)
    with np.errstate(invalid="ignore"):
        imaged = off_axis_angle(lens.unproject(u, v)) <= lens.max_theta
    for row in rows:
        reference = images[("reference", row["scene"])]
        mine = images[(row["twin"], row["scene"])]
        row["psnr_vs_reference_db"] = (round(float(jdr.metrics.psnr(reference, mine, imaged)), 2)
                                       if row["twin"] != "reference" else "")
    return rows


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", default="512x384")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--scenes", default="box,teddy")
    parser.add_argument("--lenses", default=";".join(LENSES), help="';'-separated lenses Blender renders exactly")
    parser.add_argument("--no-dof", action="store_true", help="render without the scenes' depth of field")
    parser.add_argument("--out", help="CSV of every (lens, twin, scene)")
    args = parser.parse_args(argv)
    if args.no_dof:  # a measurement switch of this study only: the datasets always keep their depth of field
        from datagen.render import Renderer

        Renderer.set_depth_of_field = lambda self, focus_distance, fstop: setattr(self.camera.data.dof,
                                                                                  "use_dof", False)
    lenses = [spec for spec in args.lenses.split(";") if spec]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for spec in lenses:
            rows += measure(spec, args.size, args.samples, args.scenes.split(","), Path(tmp), no_dof=args.no_dof)
    for spec in lenses:
        mine = [r for r in rows if r["lens"] == spec]
        direct = [r for r in mine if r["twin"] == "auto"]
        resampled = [r for r in mine if r["twin"] == "resampled"]
        ratio = np.median([b["run_wall_seconds"] for b in resampled]) / np.median([a["run_wall_seconds"]
                                                                                   for a in direct])
        print(f"{spec}: master {resampled[0]['master_size']} px; wall {direct[0]['run_wall_seconds']:.1f} s direct, "
              f"{resampled[0]['run_wall_seconds']:.1f} s resampled ({ratio:.2f}x); PSNR against the reference: "
              + ", ".join(f"{a['scene']} direct {a['psnr_vs_reference_db']:.2f} / resampled "
                          f"{b['psnr_vs_reference_db']:.2f} dB" for a, b in zip(direct, resampled))
              + "; residual direct " + ", ".join(f"{r['residual_px']:.3f}" for r in direct)
              + " / resampled " + ", ".join(f"{r['residual_px']:.3f}" for r in resampled) + " px")
    if args.out:
        from benchmark.studies._study import write_rows

        write_rows(args.out, rows)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
