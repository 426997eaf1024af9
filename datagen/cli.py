"""``jdr render`` and ``jdr calibrate``: the dataset commands.

They are added to the ``jdr`` command through the ``jdr.commands`` entry-point group (the library itself never
imports datagen).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jdr.cameras import LENS_GRAMMAR

__all__ = ["register"]


def _cmd_render(args) -> int:
    from .calibrate import parse_board
    from .dataset import merge_manifests, render_dataset

    if args.merge:
        print(f"wrote {merge_manifests(args.out)}")
        return 0
    scenes = [s for s in args.scenes.split(",") if s] if args.scenes else None
    manifest = render_dataset(args.out, preset=args.preset, scenes=scenes, frames=args.frames, size=args.size,
                              fov_deg=args.fov, samples=args.samples, board_samples=args.board_samples,
                              seed=args.seed, shard=args.shard, boards=args.boards, progress=not args.quiet,
                              allow_large=args.allow_large, lens=args.lens,
                              board_denoise=False if args.no_board_denoise else True if args.board_denoise else None,
                              linear=not args.no_linear, device=args.device, dask=args.dask,
                              threads=args.threads, fast=args.fast,
                              board=None if args.board is None else parse_board(args.board), twin=args.twin,
                              views=args.views, lens_random=args.lens_random, textures=args.textures,
                              poses=args.poses)
    seconds = [f["seconds"] for f in manifest["files"].values()]
    print(f"{args.out}: {len(manifest['files'])} views in this manifest, {sum(seconds):.1f} s of rendering")
    return 0


def _cmd_calibrate(args) -> int:
    from jdr.errors import JdrInputError

    from .calibrate import QualityLimits, calibrate_dataset, calibrate_images, parse_board

    if not (args.max_rms > 0):
        raise JdrInputError(f"--max-rms must be > 0 px, got {args.max_rms:g}")
    limits = QualityLimits(max_rms_px=args.max_rms, max_board_rms_px=2 * args.max_rms)

    if args.images is not None:
        if args.dir is not None:
            raise JdrInputError("give a dataset folder or --images DIR, not both")
        missing = [name for name in ("board", "square", "out") if getattr(args, name) is None]
        if missing:
            raise JdrInputError(f"--images needs {', '.join('--' + m for m in missing)}")
        result = calibrate_images(args.images, board=parse_board(args.board), square=args.square, out=args.out,
                                  yaml=args.yaml, progress=not args.quiet, force=args.force, limits=limits,
                                  plot=args.plot, linear_corners=(args.corners or "srgb") == "linear")
        for line in result.report():
            print(line)
        K, D = result.K, result.D
        print(f"{args.out}: {int(result.used.sum())} of {len(result.files)} photos used, reprojection RMS "
              f"{result.rms:.3f} px; fx = {K[0, 0]:.3f}, fy = {K[1, 1]:.3f}, centre ({K[0, 2]:.3f}, {K[1, 2]:.3f}), "
              f"D = [{', '.join(f'{v:.6f}' for v in D)}]" + (f"; wrote {args.yaml}" if args.yaml else ""))
        _print_trust(result, limits)
        return 0
    if args.dir is None:
        raise JdrInputError("give a dataset folder (written by 'jdr render') or --images DIR")
    for name in ("board", "square", "out"):
        if getattr(args, name) is not None:
            raise JdrInputError(f"--{name} applies to --images; a rendered dataset knows its boards")
    result = calibrate_dataset(args.dir, yaml=args.yaml, force=args.force, limits=limits, plot=args.plot,
                               linear_corners=(args.corners or "linear") == "linear")
    for name, line in zip(result.files, result.report(), strict=True):
        if name in result.unposed:  # a dataset's boards are many: only those left out are named
            print(line)
    print(f"{Path(args.dir) / 'calibration.h5'}: {int(result.used.sum())} of {len(result.files)} boards used, "
          f"reprojection RMS {result.rms:.3f} px; f = {result.K[0, 0]:.2f} px, centre ({result.K[0, 2]:.2f}, "
          f"{result.K[1, 2]:.2f}); calibrated vs analytic map: {result.map_rms_px:.3f} px RMS, "
          f"{result.map_max_px:.3f} px max")
    _print_trust(result, limits)
    return 0


def _print_trust(result, limits) -> None:
    """The predicted uncertainty line, the warnings under the gate's ``limits``, and a forced calibration's reasons."""
    import sys

    if result.trust is not None:
        print(result.trust.summary())
        for line in result.trust.warnings(limits):
            print(f"warning: {line}", file=sys.stderr)
    if result.quality != "ok":
        print(f"warning: written with --force although {result.quality[len('forced: '):]}", file=sys.stderr)


def _cmd_verify(args) -> int:
    from .verify import verify_dataset

    result = verify_dataset(args.dir, reference=args.reference, tolerance=args.tolerance, csv=args.csv)
    for problem in result.problems:
        print(f"{args.dir}: {problem}")
    for note in result.notes:
        print(f"note: {note}")
    if result.psnr:
        finite = [v for v in result.psnr if np.isfinite(v)]
        summary = (f"worst {min(finite):.1f} dB, median {np.median(finite):.1f} dB, "
                   f"{len(result.psnr) - len(finite)} identical" if finite else "all identical")
        print(f"against {args.reference}: {len(result.psnr)} images, {summary}")
    verdict = "matches its manifest" if result.ok else f"does NOT match: {len(result.problems)} problems"
    print(f"{args.dir}: {result.checked} files checked; {verdict}")
    return 0 if result.ok else 1


def _cmd_warp(args) -> int:
    from jdr.cameras import parse_size

    from .warp import WarpSettings, warp_photos

    size = parse_size(args.size, even=False) if args.size else (512, 512)
    target = parse_size(args.target_size, even=False) if args.target_size else None
    settings = WarpSettings(lens=args.lens, fov_deg=args.fov, size=tuple(size), target_size=target and tuple(target),
                            focal_mm=args.focal_mm, sensor_mm=args.sensor_mm, supersample=args.supersample,
                            scene=args.scene)
    record = warp_photos(args.photos, args.out, settings, progress=not args.quiet)
    print(f"{args.out}: {len(record['files'])} pairs of {settings.size[0]} x {settings.size[1]} px fisheye "
          f"({settings.lens}) and {settings.target[0]} x {settings.target[1]} px pinhole views, calibration.h5")
    return 0


def register(sub) -> None:
    """Add the dataset commands to the ``jdr`` parser."""
    _add_render(sub)
    _add_warp(sub)
    _add_verify(sub)
    _add_calibrate(sub)


def _add_render(sub) -> None:
    from .presets import PRESETS
    from .render import DEVICES

    p = sub.add_parser("render", help="render a paired fisheye/pinhole dataset with Blender (headless)")
    p.add_argument("--out", required=True, help="dataset folder (re-running completes it)")
    p.add_argument("--preset", default="default", help=f"{' | '.join(PRESETS)} (default: default)")
    p.add_argument("--scenes", help="comma-separated scene names (default: the preset's)")
    p.add_argument("--frames", type=int, help="poses per scene")
    p.add_argument("--views", type=int, help="views of the random scene (--preset train: 1000); --frames by "
                   "another name")
    p.add_argument("--boards", type=int, help="chessboard images (0: none, and the exact map is written)")
    p.add_argument("--lens-random", action="store_true",
                   help="draw every fisheye view's lens (equidistant, equisolid, stereographic or Kannala-Brandt, "
                        "150-200 deg, shifted centre) and write its exact map beside it; needs --boards 0")
    p.add_argument("--textures", metavar="DIR",
                   help="a folder of images the random scene's materials choose from (default: scikit-image's)")
    p.add_argument("--board", help="the chessboard's inner corners COLSxROWS (default 9x6; odd x odd has no "
                                   "orientation mark)")
    p.add_argument("--twin", choices=["auto", "resampled"], default="auto",
                   help="how the fisheye lens renders: auto (a Blender camera where one is exact, else an "
                        "equidistant master view resampled through the lens) or resampled (always the master)")
    p.add_argument("--size", help="frame WxH (or one number for a square) in px; at most 4096 without "
                                  "--allow-large (default: the preset's, or a kb:/ocam: calibration's own frame)")
    p.add_argument("--lens", help=f"fisheye lens: {LENS_GRAMMAR} (default: equidistant)")
    p.add_argument("--allow-large", action="store_true", help="allow --size above 4096 px")
    p.add_argument("--fov", type=float, help="fisheye field of view in degrees (default 180)")
    p.add_argument("--samples", type=int, help="Cycles samples per pixel")
    p.add_argument("--board-samples", type=int, help="Cycles samples per pixel of the chessboard views")
    p.add_argument("--seed", type=int, help="seed of scenes, poses and render noise")
    oidn = p.add_mutually_exclusive_group()
    oidn.add_argument("--no-board-denoise", action="store_true",
                      help="render the chessboards without OIDN (the presets' default since jdr 0.2: denoising "
                           "shifts their corners by ~0.01 px)")
    oidn.add_argument("--board-denoise", action="store_true",
                      help="render the chessboards with OIDN (jdr 0.1's boards)")
    p.add_argument("--no-linear", action="store_true",
                   help="skip the scene-linear OpenEXR beside each scene view's PNG (the raw protocol needs them)")
    p.add_argument("--device", default="auto", choices=DEVICES,
                   help="Cycles device: auto (a GPU where bpy sees one, else the CPU; default), cpu or gpu")
    p.add_argument("--fast", action="store_true",
                   help="light-path limits, no light tree, adaptive sampling: about 30%% less render time, other "
                        "pixels (so another dataset)")
    p.add_argument("--threads", type=int, default=0, help="CPU threads of Blender (default 0: all cores; with "
                                                           "--dask each worker shares its host's cores)")
    p.add_argument("--dask", metavar="ADDRESS|local:N",
                   help="render every view as a task on a Dask cluster: a scheduler's address, or local:N "
                        "worker processes on this machine")
    p.add_argument("--poses", help="only these poses of each scene (1-3 or 2,5, out of --frames) and every "
                                   "chessboard: the whole dataset's files, which a run without --poses completes")
    p.add_argument("--shard", help="K/N: render the K-th of N deterministic parts (one manifest per shard)")
    p.add_argument("--merge", action="store_true", help="combine shard manifests into manifest.json and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_render)


def _add_warp(sub) -> None:
    p = sub.add_parser("warp", help="the fisheye view of a folder of photos, each taken as the pinhole view "
                                    "(a dataset jdr bench and jdr.learn.data read)")
    p.add_argument("photos", help="folder of photos (.png, .jpg, .bmp, .tif)")
    p.add_argument("--out", required=True, help="dataset folder to write (re-running completes it)")
    p.add_argument("--lens", default="equidistant", help=f"fisheye lens: {LENS_GRAMMAR} (default: equidistant)")
    p.add_argument("--fov", type=float, help="fisheye field of view in degrees (default 180)")
    p.add_argument("--size", help="fisheye frame WxH (or one number) in px (default 512)")
    p.add_argument("--target-size", help="pinhole frame WxH in px (default: the fisheye's)")
    p.add_argument("--focal-mm", type=float, default=16.0, help="the pinhole target's focal length (default 16)")
    p.add_argument("--sensor-mm", type=float, default=36.0, help="the pinhole target's sensor width (default 36)")
    p.add_argument("--supersample", type=int, default=4, help="rays per fisheye pixel, each way (default 4)")
    p.add_argument("--scene", default="photos", help="the scene folder the pairs go to (default: photos)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_warp)


def _add_verify(sub) -> None:
    p = sub.add_parser("verify", help="check a dataset folder against its manifest (sha256), a results CSV, or a "
                                      "regeneration elsewhere (PSNR)")
    p.add_argument("dir", help="dataset folder written by 'jdr render'")
    p.add_argument("--csv", help="a bench CSV: check that its dataset_id is this folder's")
    p.add_argument("--reference", help="another folder of the same dataset to compare image by image")
    p.add_argument("--tolerance", type=float, help="PSNR in dB each image must reach against --reference")
    p.set_defaults(handler=_cmd_verify)


def _add_calibrate(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate the fisheye from a dataset's chessboards (calibration.h5), "
                                         "or a camera from chessboard photos (--images)")
    p.add_argument("dir", nargs="?", help="dataset folder written by 'jdr render'")
    p.add_argument("--images", help="folder of chessboard photos (.png, .jpg) of one camera, all one size")
    p.add_argument("--board", help="inner corners COLSxROWS, as OpenCV's patternSize (with --images)")
    p.add_argument("--square", type=float, help="side of a board square in metres (with --images)")
    p.add_argument("--out", help="calibration file to write, .h5 (with --images)")
    p.add_argument("--yaml", help="also write the estimated lens as an OpenCV FileStorage .yaml/.xml")
    p.add_argument("--plot", help="also write a PNG of the corners' coverage and the predicted map error")
    p.add_argument("--max-rms", type=float, default=2.0,
                   help="reprojection RMS (px) above which the calibration is refused, a used board's limit "
                        "twice it (default 2.0)")
    p.add_argument("--force", action="store_true",
                   help="write a calibration that fails the quality checks (RMS, fx/fy, centre), marked as forced")
    p.add_argument("--corners", choices=["srgb", "linear"],
                   help="refine the corners on linear light (the default for a rendered dataset: what the "
                        "renderer's pixel filter mixes) or on the image's sRGB values (the default for --images)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_calibrate)
