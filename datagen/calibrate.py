"""Fisheye calibration from rendered chessboards and the reverse maps (thesis section 4.2).

``jdr calibrate DIR``: find the 9 x 6 inner corners of every board in
``DIR/chessboards`` (``cv2.findChessboardCornersSB`` with its accuracy flag,
refined by ``cv2.cornerSubPix`` over a window that scales with the image), run ``cv2.fisheye.calibrate``
(fixed skew, extrinsics re-estimated in each step), drop boards whose RMS
reprojection error exceeds three times the median and calibrate again, then
write ``DIR/calibration.h5``:

- ``/calibrated``: the reverse map from the estimated K, D (16 mm target),
  with ``K``, ``D`` (attributes kind, size, fov_deg, focal_mm, sensor_mm);
- ``/analytic``: the exact map of the ideal lens;
- ``/calibration``: ``rms`` (px), ``per_board_rms`` (px), ``used`` (bool per
  board), ``corners`` (boards x 54 x 2, NaN where not found), ``files``, and
  attributes ``map_rms_px``, ``map_max_px`` (calibrated vs analytic map over the
  valid mask), ``boards_found``, ``boards_used``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jdr._io import atomic_path, check_output_file
from jdr.errors import JdrInputError
from jdr.maps import RectificationMap, analytic_map, opencv_map, valid_mask, write_map_node

from .render import BOARD_SQUARES

__all__ = ["CalibrationResult", "refine_window_for", "detect_corners", "calibrate_fisheye", "calibrate_dataset"]

PATTERN = (BOARD_SQUARES[0] - 1, BOARD_SQUARES[1] - 1)


@dataclass
class CalibrationResult:
    K: np.ndarray
    D: np.ndarray
    rms: float
    per_board_rms: np.ndarray
    used: np.ndarray
    corners: np.ndarray
    files: list[str]
    map_rms_px: float
    map_max_px: float


def refine_window_for(size: int) -> int:
    """The ``cv2.cornerSubPix`` half-window for boards rendered at ``size`` px: ``size / 128``.

    The squares, and the stretch over which a corner is a clean saddle, scale
    with the image. Measured (calibrated vs analytic map, RMS): at 256 px (40
    boards) half-windows 1/2/3/4 gave 0.41/0.059/0.10/0.35 px; at 512 px (150
    boards) 1/2/3/4/5/6 gave 0.39/0.111/0.042/0.026/0.051/0.061 px.
    """
    return max(1, int(round(size / 128)))


def detect_corners(path: Path, *, refine_window: int | None = None) -> np.ndarray | None:
    """The 54 inner corners (x, y) of one board image, or None when not found.

    ``cv2.findChessboardCornersSB`` finds the board; ``cv2.cornerSubPix`` over a
    ``(2 w + 1)``-pixel window then refines each corner (``w`` from
    :func:`refine_window_for` unless given; 0 turns the refinement off). The
    refinement removes a bias of about 0.2 px in the principal point that the SB
    corners carry (calibrated map 0.29 -> 0.059 px RMS from the analytic one at
    256 px, 0.39 -> 0.026 px at 512 px).
    """
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise JdrInputError(f"{path}: not a readable image")
    if refine_window is None:
        refine_window = refine_window_for(max(image.shape))
    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCornersSB(image, PATTERN, flags=flags)
    if not found:
        return None
    if refine_window:
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
        corners = cv2.cornerSubPix(image, corners.astype(np.float32), (refine_window, refine_window), (-1, -1),
                                   criteria)
    return corners.reshape(-1, 2).astype(np.float64)


def _object_points(square: float) -> np.ndarray:
    grid = np.zeros((PATTERN[0] * PATTERN[1], 3))
    grid[:, :2] = np.mgrid[0:PATTERN[0], 0:PATTERN[1]].T.reshape(-1, 2) * square
    return grid


def calibrate_fisheye(corners: list[np.ndarray], size: int, square: float, fov_deg: float):
    """``cv2.fisheye.calibrate`` with one round of outlier rejection; returns K, D, rms, per-board rms, used."""
    obj = _object_points(square)
    f0 = size / np.deg2rad(fov_deg)
    K0 = np.array([[f0, 0, (size - 1) / 2], [0, f0, (size - 1) / 2], [0, 0, 1.0]])
    flags = (cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    used = np.ones(len(corners), bool)
    for _ in range(2):
        objs = [obj.reshape(-1, 1, 3) for k in range(len(corners)) if used[k]]
        imgs = [corners[k].reshape(-1, 1, 2) for k in range(len(corners)) if used[k]]
        try:
            rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(objs, imgs, (size, size), K0.copy(), np.zeros((4, 1)),
                                                             flags=flags, criteria=criteria)
        except cv2.error as exc:
            reason = str(exc).strip().splitlines()[-1].strip("> ")
            raise JdrInputError(f"cv2.fisheye.calibrate failed on {len(objs)} boards: {reason}") from None
        per_board = np.full(len(corners), np.nan)
        idx = np.nonzero(used)[0]
        for j, k in enumerate(idx):
            projected, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rvecs[j], tvecs[j], K, D)
            per_board[k] = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - corners[k]) ** 2, axis=1))))
        # boards dropped earlier keep NaN: only the ones in this fit are judged
        median = np.nanmedian(per_board[used])
        outliers = used & (per_board > 3 * median)
        if not outliers.any() or used.sum() - outliers.sum() < 6:
            break
        used &= ~outliers
    return K, D.reshape(-1), float(rms), per_board, used


def calibrate_dataset(root: str | os.PathLike) -> CalibrationResult:
    """Calibrate a rendered dataset and write ``calibration.h5``; see the module docstring."""
    root = Path(root)
    from .dataset import load_manifest

    if not root.is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if root.exists() else 'no such dataset folder'}")
    check_output_file(root / "calibration.h5")
    manifest = load_manifest(root)
    if manifest is None:
        raise JdrInputError(f"{root}: no manifest.json (render the dataset with 'jdr render' first)")
    settings = manifest["settings"]
    try:
        size, fov = int(settings["size"]), float(settings["fov_deg"])
        focal, sensor = float(settings["focal_mm"]), float(settings["sensor_mm"])
        square = float(settings["square_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise JdrInputError(f"{root / 'manifest.json'}: damaged settings ({type(exc).__name__}: {exc}); "
                            "re-render the dataset with 'jdr render'") from None
    files = sorted(p for p in (root / "chessboards").glob("*.png")) if (root / "chessboards").is_dir() else []
    if not files:
        raise JdrInputError(f"{root}: no chessboard images in chessboards/")
    detections = [detect_corners(p) for p in files]
    found = [k for k, c in enumerate(detections) if c is not None]
    if len(found) < 4:
        raise JdrInputError(f"{root}: corners found on {len(found)} of {len(files)} boards; need at least 4")
    K, D, rms, per_board_found, used_found = calibrate_fisheye([detections[k] for k in found], size, square, fov)
    corners = np.full((len(files), PATTERN[0] * PATTERN[1], 2), np.nan)
    per_board = np.full(len(files), np.nan)
    used = np.zeros(len(files), bool)
    for j, k in enumerate(found):
        corners[k] = detections[k]
        per_board[k] = per_board_found[j]
        used[k] = used_found[j]
    ax, ay = analytic_map(size, fov, focal, sensor)
    cx, cy = opencv_map(K, D, size, focal, sensor)
    mask = valid_mask(ax, ay)
    err = np.hypot(cx - ax, cy - ay)[mask]
    result = CalibrationResult(K, D, rms, per_board, used, corners, [p.name for p in files],
                               float(np.sqrt(np.mean(err**2))), float(err.max()))
    import h5py

    common = dict(fov_deg=fov, focal_mm=focal, sensor_mm=sensor)
    with atomic_path(root / "calibration.h5") as tmp:
        with h5py.File(tmp, "w") as handle:
            write_map_node(handle.create_group("calibrated"),
                           RectificationMap(cx, cy, kind="calibrated", K=K, D=D, **common))
            write_map_node(handle.create_group("analytic"), RectificationMap(ax, ay, kind="analytic", **common))
            cal = handle.create_group("calibration")
            cal["rms"] = rms
            cal["per_board_rms"] = per_board
            cal["used"] = used
            cal["corners"] = corners
            cal["files"] = np.array(result.files, dtype="S")
            cal.attrs.update(map_rms_px=result.map_rms_px, map_max_px=result.map_max_px, boards_found=len(found),
                             boards_used=int(used.sum()), boards=len(files),
                             flags="RECOMPUTE_EXTRINSIC|FIX_SKEW|USE_INTRINSIC_GUESS",
                             subpix_half_window=refine_window_for(size),
                             manifest=json.dumps(manifest["identity"]))
    if (root / "manifest.json").is_file():  # the dataset card now lists the calibration too
        from .card import write_card

        write_card(root, manifest)
    return result
