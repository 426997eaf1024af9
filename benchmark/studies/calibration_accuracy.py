r"""How close the calibrated reverse map comes to the exact one, per corner-refinement rule and board set.

For each seed, renders (once, cached) the chessboards of ``jdr render --preset paper
--scenes box --frames 1 --samples 1 --seed N`` (150 boards at 512 px; the boards
do not depend on the scene, and ``--samples`` only touches the one scene pair),
finds the corners once (``cv2.findChessboardCornersSB``), then for every rule
refines them, calibrates (:func:`datagen.calibrate.calibrate_fisheye`) and
measures the calibrated map against the analytic one over the valid mask (RMS
and max, px), beside the error the fit predicts for itself (its covariance
propagated to the map, :func:`datagen.calibrate.assess_trust`) and the two-halves
cross-validation. Rules:

- ``none``: the SB corners as they are;
- ``global``: ``cornerSubPix`` with the half-window ``size / 128`` on the PNG's
  sRGB values (chosen on seed 0's boards);
- ``global-linear``: the same on linear-light values (what ``jdr calibrate DIR``
  uses: the render's pixel filter mixes black and white in linear light);
- ``frac:F``: a half-window of ``F`` times each corner's distance to its nearest
  grid neighbour (:func:`datagen.calibrate.refine_corners`, ``jdr calibrate --images``).

Tuning discipline (issue 9, part 4): choose a rule on the ``--tune`` seeds and
report it on the others, which no choice has seen. Usage::

    python -m benchmark.studies.calibration_accuracy --tune 0,11 --seeds 101,102,103,104,105 \
        --cache data/boards --out results/calibration_accuracy.csv
    # the same board poses rendered without OIDN (and optionally more samples):
    # the boards of jdr 0.1 (8 samples with OIDN), or other board render settings:
    python -m benchmark.studies.calibration_accuracy ... --board-samples 8 --board-denoise
    python -m benchmark.studies.calibration_accuracy ... --no-board-denoise [--board-samples 32]
    # the default preset's 40 boards at 256 px:
    python -m benchmark.studies.calibration_accuracy --preset default ...
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

DEFAULT_RULES = ("none", "global", "global-linear", "frac:0.15", "frac:0.2", "frac:0.25", "frac:0.3", "frac:0.35", "frac:0.4")


def board_set(cache: Path, seed: int, *, board_samples: int | None = None, board_denoise: bool | None = None,
              preset: str = "paper") -> Path:
    """The rendered board set of ``seed`` and ``preset``, rendered on first use.

    With the preset's board settings unless told others. The cache folder names the settings it holds: ``PRESET-
    boards-seedN[-sppS][-no-oidn]`` (``-sppS`` unless 8 samples, ``-no-oidn`` without OIDN).
    """
    from datagen.dataset import render_dataset
    from datagen.presets import PRESETS

    base = PRESETS[preset].render
    samples = board_samples or base.board_samples
    requested = board_denoise if board_denoise is not None else base.board_denoise
    denoise = base.denoise if requested is None else requested
    root = cache / (f"{preset}-boards-seed{seed}" + (f"-spp{samples}" if samples != 8 else "") +
                    ("-no-oidn" if not denoise else ""))
    render_dataset(root, preset=preset, scenes=["box"], frames=1, samples=1, seed=seed, progress=True,
                   board_samples=samples, board_denoise=denoise)
    return root


def _sb_corners(paths):
    from datagen.calibrate import find_board

    images, corners = [], []
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        points = find_board(image)
        if points is not None:
            images.append(image)
            corners.append(points)
    return images, corners


def _refine(rule: str, image, corners, size):
    from datagen.calibrate import PATTERN, refine_corners, refine_window_for, subpixel

    if rule == "none":
        return corners
    if rule == "global":
        return subpixel(image, corners, refine_window_for(size))
    if rule == "global-linear":  # what jdr calibrate DIR does since linear-light refinement
        return subpixel(image, corners, refine_window_for(size), linear=True)
    if rule.startswith("frac:"):
        return refine_corners(image, corners, PATTERN, fraction=float(rule[5:]))
    raise SystemExit(f"unknown rule {rule!r}")


def measure(root: Path, rules) -> list[dict]:
    """Every corner rule of ``rules`` on one board set: map RMS and max from the exact map, the predicted error."""
    from datagen.calibrate import PATTERN, assess_trust, calibrate_fisheye
    from datagen.manifest import load_manifest
    from jdr.errors import JdrInputError
    from jdr.maps import RectificationMap, analytic_map, opencv_map, valid_mask

    settings = load_manifest(root)["settings"]
    size, fov = int(settings["size"]), float(settings["fov_deg"])
    images, sb = _sb_corners(sorted((root / "chessboards").glob("*.png")))
    ax, ay = analytic_map(size, fov)
    mask = valid_mask(ax, ay)
    rows = []
    for rule in rules:
        start = time.perf_counter()
        corners = [_refine(rule, image, c, size) for image, c in zip(images, sb)]
        try:
            fit = calibrate_fisheye(corners, size, float(settings["square_m"]), fov)
            K, D, rms, used = fit.K, fit.D, fit.rms, fit.used
        except JdrInputError as exc:  # a rule that breaks the calibration is a result, not the end of the run
            print(f"seed {settings['seed']:4d} {rule:10s} FAILED: {exc}", flush=True)
            rows.append(dict(seed=settings["seed"], rule=rule, boards_found=len(sb), boards_used=0,
                             reprojection_rms_px=float("nan"), map_rms_px=float("nan"), map_max_px=float("nan"),
                             f_px=float("nan"), cx=float("nan"), cy=float("nan"),
                             predicted_map_error_px=float("nan"), cross_validation_px=float("nan"),
                             seconds=round(time.perf_counter() - start, 2)))
            continue
        cx, cy = opencv_map(K, D, size)
        err = np.hypot(cx - ax, cy - ay)[mask]
        trust = assess_trust(fit, corners, float(settings["square_m"]), PATTERN, (size, size), 16.0, 36.0,
                             RectificationMap(cx, cy, kind="calibrated"), mask)
        rows.append(dict(seed=settings["seed"], rule=rule, boards_found=len(sb), boards_used=int(used.sum()),
                         reprojection_rms_px=round(rms, 4), map_rms_px=round(float(np.sqrt(np.mean(err**2))), 4),
                         map_max_px=round(float(err.max()), 4), f_px=round(float(K[0, 0]), 3),
                         cx=round(float(K[0, 2]), 3), cy=round(float(K[1, 2]), 3),
                         predicted_map_error_px=round(trust.expected_px, 4),
                         cross_validation_px=round(trust.cross_validation_px, 4),
                         seconds=round(time.perf_counter() - start, 2)))
        print(f"seed {settings['seed']:4d} {rule:10s} map RMS {rows[-1]['map_rms_px']:.4f} px, max "
              f"{rows[-1]['map_max_px']:.4f}; reprojection {rms:.4f}; f {K[0, 0]:.3f} (true "
              f"{size / np.deg2rad(fov):.3f}), c ({K[0, 2]:.3f}, {K[1, 2]:.3f}); {used.sum()}/{len(sb)} boards; "
              f"predicted {trust.expected_px:.4f}, halves {trust.cross_validation_px:.4f}",
              flush=True)
    return rows


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tune", default="0,11", help="seeds a rule may be chosen on (default 0,11)")
    parser.add_argument("--seeds", default="101,102,103,104,105", help="seeds to report on, never used for a choice")
    parser.add_argument("--rules", default=",".join(DEFAULT_RULES))
    parser.add_argument("--cache", default="data/boards", help="folder of rendered board sets")
    parser.add_argument("--out", help="CSV of every (seed, rule)")
    parser.add_argument("--board-samples", type=int, help="render the boards with this many samples (default: "
                        "the preset's, 64)")
    parser.add_argument("--no-board-denoise", action="store_true", help="render the boards without OIDN (the "
                        "presets' default since jdr 0.2)")
    parser.add_argument("--board-denoise", action="store_true", help="render the boards with OIDN (jdr 0.1's "
                        "boards)")
    parser.add_argument("--preset", default="paper", help="whose boards: paper (150 at 512 px, default) or "
                        "default (40 at 256 px)")
    args = parser.parse_args(argv)
    tune = [int(s) for s in args.tune.split(",") if s]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    if set(tune) & set(seeds):
        print("a seed cannot be both a tuning and a reporting seed", file=sys.stderr)
        return 2
    rules = [r for r in args.rules.split(",") if r]
    cache = Path(args.cache)
    rows = []
    for seed in tune + seeds:
        root = board_set(cache, seed, board_samples=args.board_samples,
                         board_denoise=False if args.no_board_denoise else True if args.board_denoise else None,
                         preset=args.preset)
        for row in measure(root, rules):
            rows.append(dict(row, role="tune" if seed in tune else "report", boards=root.name))
    tuned = {r: np.mean([x["map_rms_px"] for x in rows if x["rule"] == r and x["role"] == "tune"]) for r in rules}
    tuned = {r: (v if np.isfinite(v) else np.inf) for r, v in tuned.items()}
    best = min(tuned, key=tuned.get)
    print(f"\nchosen on seeds {tune}: {best} (mean map RMS there {tuned[best]:.4f} px)")
    print(f"{'rule':10s} " + " ".join(f"{'tune ' + str(s):>9s}" for s in tune) +
          " " + " ".join(f"{s:>7d}" for s in seeds) + "   median   worst (report seeds)")
    for rule in rules:
        tune_values = [next(x["map_rms_px"] for x in rows if x["rule"] == rule and x["seed"] == s) for s in tune]
        values = [next(x["map_rms_px"] for x in rows if x["rule"] == rule and x["seed"] == s) for s in seeds]
        print(f"{rule:10s} " + " ".join(f"{v:9.4f}" for v in tune_values) + " " +
              " ".join(f"{v:7.4f}" for v in values) +
              (f"   {np.median(values):.4f}   {np.max(values):.4f}" if values else "") + (" <- chosen" if rule == best
                                                                                          else ""))
    if args.out:
        from benchmark.studies._study import write_rows

        write_rows(args.out, rows)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
