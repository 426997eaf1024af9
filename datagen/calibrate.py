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

A dataset rendered through another lens (``jdr render --lens``, any ``W x H``)
is calibrated the same way; its ``/analytic`` map is the exact map of the lens
that was rendered.

``jdr calibrate --images DIR --board COLSxROWS --square METRES --out CALIB.h5``
calibrates a real camera from chessboard photographs (:func:`calibrate_images`):
the same ``/calibrated`` and ``/calibration`` content, without an analytic map
(no truth is known), plus a per-photo report and ``--yaml`` for OpenCV.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jdr.cameras import Equidistant, KannalaBrandt, lens_from_dict
from jdr.errors import JdrInputError
from jdr.files import atomic_path, check_free_space, check_output_file, decode_image
from jdr.maps import RectificationMap, analytic_map, lens_map, opencv_map, write_map_node

from .corners import (
    PATTERN,
    SUBPIX_FRACTION,
    canonical_order,
    detect_corners,
    find_board,
    linear_light,
    parse_board,
    refine_corners,
    refine_window_for,
    subpixel,
)
from .render import BOARD_SQUARES

__all__ = ["Calibration", "CalibrationResult", "refine_window_for", "detect_corners", "find_board", "subpixel", "linear_light", "refine_corners",
           "calibrate_fisheye", "preferred_fit", "calibrate_dataset", "FisheyeFit", "QualityLimits", "assess_fit", "Trust",
           "assess_trust", "canonical_order", "RESTART_FOVS", "PERIPHERY_WARNING",
           "calibrate_images", "parse_board", "PhotoCalibration", "PHOTO_SUFFIXES", "SUBPIX_FRACTION"]

PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass
class Calibration:
    """A calibration as written: the estimated lens, one entry per board image, and how far to trust it.

    What both :func:`calibrate_dataset` (rendered boards) and :func:`calibrate_images`
    (photographs) return.

    Attributes
    ----------
    K, D : ndarray
        The Kannala-Brandt intrinsics (OpenCV's ``cv2.fisheye``): 3 x 3 and 4 coefficients.
    size : tuple of int
        ``(width, height)`` of the images, px.
    rms : float
        Reprojection RMS over the used boards, px.
    per_board_rms : ndarray
        Each image's reprojection RMS under the final lens (NaN where no board was found).
    used : ndarray
        Which images the fit kept.
    corners : ndarray
        ``(images, points, 2)`` detected corners, NaN where no board was found.
    files : list of str
        The images' names.
    trust : Trust or None
        The predicted uncertainty, the cross-validation and the coverage.
    quality : str
        ``ok``, or ``forced: <reasons>`` for a fit the gate refused and ``--force`` kept.
    map_rms_px, map_max_px : float
        Rendered boards only: the calibrated map's RMS and largest distance from the exact map, px.
    rotated : tuple of str
        Photos only: the photos whose EXIF rotation was ignored.
    """

    K: np.ndarray
    D: np.ndarray
    size: tuple[int, int]
    rms: float
    per_board_rms: np.ndarray
    used: np.ndarray
    corners: np.ndarray
    files: list[str]
    trust: "Trust | None" = None
    quality: str = "ok"
    map_rms_px: float = float("nan")
    map_max_px: float = float("nan")
    rotated: tuple[str, ...] = ()
    #: The images whose board OpenCV could not initialise a pose for (at the rim), left out of the fit.
    unposed: tuple[str, ...] = ()

    def report(self) -> list[str]:
        """One line per image: board found, used or dropped, reprojection RMS under the final lens."""
        lines = []
        for name, rms, used, corners in zip(self.files, self.per_board_rms, self.used, self.corners, strict=True):
            turned = " (EXIF rotation ignored: the sensor's frame)" if name in self.rotated else ""
            if np.isnan(corners).all():
                lines.append(f"{name}: no board found (skipped){turned}")
            elif name in self.unposed:
                rms_text = f"; under the final lens {rms:.3f} px" if np.isfinite(rms) else ""
                lines.append(f"{name}: board found, left out of the fit: OpenCV cannot initialise its pose (near or "
                             f"beyond 90 deg off the axis){rms_text}{turned}")
            elif not used:
                rms_text = f"{rms:.3f} px" if np.isfinite(rms) else "no pose"
                lines.append(f"{name}: board found, dropped as an outlier (reprojection RMS {rms_text}){turned}")
            else:
                lines.append(f"{name}: board found, reprojection RMS {rms:.3f} px{turned}")
        return lines


#: The result types of the two pipelines before jdr 0.3: one type now.
CalibrationResult = PhotoCalibration = Calibration


def _object_points(square: float, pattern: tuple[int, int] = PATTERN) -> np.ndarray:
    grid = np.zeros((pattern[0] * pattern[1], 3))
    grid[:, :2] = np.mgrid[0:pattern[0], 0:pattern[1]].T.reshape(-1, 2) * square
    return grid


@dataclass
class FisheyeFit:
    """One ``cv2.fisheye.calibrate`` fit with its outlier rejection (:func:`calibrate_fisheye`).

    ``per_board`` is every board's reprojection RMS under the final lens (NaN
    where a dropped board's pose could not be solved); ``used`` the boards in
    the final fit, whose poses are ``rvecs`` / ``tvecs`` (one per used board,
    in order); ``starts`` how many initial lenses were tried.
    """

    K: np.ndarray
    D: np.ndarray
    rms: float
    per_board: np.ndarray
    used: np.ndarray
    rvecs: list
    tvecs: list
    starts: int = 1
    #: The boards left out because OpenCV could not initialise their poses (at the rim; :func:`_fit_once`).
    unposed: np.ndarray | None = None


_FIT_FLAGS = (cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
              | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)
_FIT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
#: Fields of view (deg) of the equidistant lenses a calibration restarts from when the first start
#: gives an implausible lens (:func:`calibrate_fisheye`); 180 deg is the first start.
RESTART_FOVS = (120.0, 150.0, 210.0, 240.0, 270.0)
#: Rounds of outlier rejection at most.
MAX_REJECTION_ROUNDS = 5


#: The share of the boards a fit may leave out because OpenCV cannot initialise their poses.
MAX_UNPOSED_SHARE = 0.25


def _fit_once(obj, corners, used, size, K0, unposed=None):
    """One ``cv2.fisheye.calibrate`` of the ``used`` boards.

    A board whose pose OpenCV cannot initialise (a homography of its undistorted corners
    does not exist near or beyond 90 deg off the axis: "Cannot compute the initial pose for
    input array N", or an assertion that names no board) is left out and marked in
    ``unposed`` (then not in ``used``), and the fit repeated: the named board, else the one
    reaching farthest from the centre. At most :data:`MAX_UNPOSED_SHARE` of the boards.
    """
    unposed = np.zeros(len(corners), bool) if unposed is None else unposed
    cx, cy = K0[0, 2], K0[1, 2]
    while True:
        picked = np.nonzero(used)[0]
        objs = [obj.reshape(-1, 1, 3)] * len(picked)
        imgs = [corners[k].reshape(-1, 1, 2) for k in picked]
        try:
            rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(objs, imgs, size, np.array(K0, np.float64),
                                                             np.zeros((4, 1)), flags=_FIT_FLAGS,
                                                             criteria=_FIT_CRITERIA)
            break
        except cv2.error as exc:
            reason = str(exc).strip().splitlines()[-1].strip("> ")
            named = re.search(r"input array (\d+)", str(exc))
            if named and int(named.group(1)) < len(picked):
                culprit = picked[int(named.group(1))]
            elif "Assertion failed" in str(exc) or "degenerate" in str(exc) or "minimumHomographyPoints" in str(exc):
                reach = [np.nanmax(np.hypot(corners[k][:, 0] - cx, corners[k][:, 1] - cy)) for k in picked]
                culprit = picked[int(np.argmax(reach))]
            else:
                culprit = None
            if culprit is None or unposed.sum() + 1 > MAX_UNPOSED_SHARE * len(corners) or len(picked) <= 6:
                raise JdrInputError(f"cv2.fisheye.calibrate failed on {len(objs)} boards: {reason}") from None
            used[culprit], unposed[culprit] = False, True
    if not np.isfinite(rms) or not np.isfinite(K).all() or not np.isfinite(D).all():
        raise JdrInputError(f"cv2.fisheye.calibrate diverged on {len(objs)} boards (non-finite result)")
    return float(rms), K, D.reshape(-1), list(rvecs), list(tvecs)


def _board_rms(obj, points, rvec, tvec, K, D) -> float:
    projected, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rvec, tvec, K, D.reshape(4, 1))
    return float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - points) ** 2, axis=1))))


def _dropped_board_rms(obj, points, K, D) -> float:
    """A board outside the fit, judged by the fit's lens: its pose solved alone (``cv2.fisheye.solvePnP``)."""
    try:
        ok, rvec, tvec = cv2.fisheye.solvePnP(obj.reshape(-1, 1, 3), points.reshape(-1, 1, 2), K, D.reshape(4, 1))
    except cv2.error:
        return float("nan")
    return _board_rms(obj, points, rvec, tvec, K, D) if ok else float("nan")


def _rejecting_fit(obj, corners, size, K0, start: np.ndarray | None = None) -> FisheyeFit:
    """Fit, drop boards above three times the median RMS, refit (from ``K0`` again) until none is left.

    At most :data:`MAX_REJECTION_ROUNDS` rounds, at least 6 boards kept; ``start``: the boards of the first fit
    (default all).
    """
    used = np.ones(len(corners), bool) if start is None else np.asarray(start, bool).copy()
    unposed = np.zeros(len(corners), bool)
    for round_ in range(MAX_REJECTION_ROUNDS):
        rms, K, D, rvecs, tvecs = _fit_once(obj, corners, used, size, K0, unposed)
        fitted = np.nonzero(used)[0]
        per_board = np.full(len(corners), np.nan)
        for j, k in enumerate(fitted):
            per_board[k] = _board_rms(obj, corners[k], rvecs[j], tvecs[j], K, D)
        outliers = used & (per_board > 3 * np.median(per_board[fitted]))
        if not outliers.any() or used.sum() - outliers.sum() < 6 or round_ == MAX_REJECTION_ROUNDS - 1:
            break
        used &= ~outliers
    for k in np.nonzero(~used)[0]:
        per_board[k] = _dropped_board_rms(obj, corners[k], K, D)
    return FisheyeFit(K, D, rms, per_board, used, rvecs, tvecs, unposed=unposed)


#: Random subsets of boards :func:`consensus_boards` tries at most, and the boards in each.
CONSENSUS_TRIALS, CONSENSUS_SUBSET = 40, 6
#: The fewest trials, and the probability that one of them drew only boards the best lens keeps, before it stops.
CONSENSUS_MIN_TRIALS, CONSENSUS_CONFIDENCE = 8, 0.99
# a trial's lens only has to tell good boards from bad: 30 iterations, not the final fit's 200
_CONSENSUS_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-6)


def _trials_needed(kept: float, subset: int, trials: int) -> int:
    """Trials after which a subset of only kept boards (share ``kept``) was drawn with :data:`CONSENSUS_CONFIDENCE`."""
    clean = kept ** subset
    if clean >= 1.0:
        return CONSENSUS_MIN_TRIALS
    if clean <= 0.0:
        return trials
    enough = np.log(1.0 - CONSENSUS_CONFIDENCE) / np.log(1.0 - clean)
    return int(min(trials, max(CONSENSUS_MIN_TRIALS, np.ceil(enough))))


def consensus_boards(obj, corners, size, K0, *, trials: int = CONSENSUS_TRIALS,
                     subset: int = CONSENSUS_SUBSET) -> np.ndarray:
    """The boards that agree on one lens: least median of squares over random subsets of boards.

    Each trial calibrates on ``subset`` boards (k3, k4 fixed at 0, which a few
    boards cannot pin down), solves every board's pose under that lens alone
    (``cv2.fisheye.solvePnP``) and scores the lens by the median board RMS; the
    best lens keeps the boards within three times its median. Robust to just
    under half of the boards coming from elsewhere (another camera's zoom mode,
    a misdetected grid), which pull an ordinary fit so far that no board stands
    out from the median (Rousseeuw 1984, "Least median of squares regression").
    It stops once, with the share ``w`` of boards the best lens so far keeps, the
    trials made give an all-kept subset with probability
    :data:`CONSENSUS_CONFIDENCE`: ``log(1 - p) / log(1 - w^subset)`` trials
    (Fischler and Bolles 1981, "Random sample consensus", (2)), at least
    :data:`CONSENSUS_MIN_TRIALS` and at most ``trials``: a clean folder takes 8,
    one with a third of its boards wrong all 40. Seeded: the same corners give
    the same boards.
    """
    n = len(corners)
    if n < 2 * subset:
        return np.ones(n, bool)
    rng = np.random.default_rng(0)
    flags = _FIT_FLAGS | cv2.fisheye.CALIB_FIX_K3 | cv2.fisheye.CALIB_FIX_K4
    best_score, best_kept, needed, trial = np.inf, None, trials, 0
    while trial < needed:
        trial += 1
        pick = np.sort(rng.choice(n, subset, replace=False))
        try:
            _, K, D, _, _ = cv2.fisheye.calibrate([obj.reshape(-1, 1, 3)] * subset,
                                                  [corners[k].reshape(-1, 1, 2) for k in pick], size,
                                                  np.array(K0, np.float64), np.zeros((4, 1)), flags=flags,
                                                  criteria=_CONSENSUS_CRITERIA)
        except cv2.error:
            continue
        if not (np.isfinite(K).all() and np.isfinite(D).all()):
            continue
        rms = np.array([_dropped_board_rms(obj, c, K, D.reshape(-1)) for c in corners])
        rms = np.nan_to_num(rms, nan=np.inf)  # a board this lens cannot pose is as far off as can be
        score = np.median(rms)
        if score < best_score:
            best_score, best_kept = score, rms <= 3 * score
            needed = _trials_needed(float(np.mean(best_kept)), subset, trials)
    return np.ones(n, bool) if best_kept is None else best_kept


def calibrate_fisheye(corners: list[np.ndarray], size, square: float, fov_deg: float | None = None, *,
                      pattern: tuple[int, int] = PATTERN, K0: np.ndarray | None = None,
                      limits: "QualityLimits | None" = None, consensus: bool = False) -> FisheyeFit:
    """``cv2.fisheye.calibrate`` (fixed skew, extrinsics re-estimated) with outlier rejection.

    ``size`` is ``W`` (square) or ``(W, H)``. The initial K is ``K0``, else the
    equidistant lens of ``fov_deg`` (``f = W / fov``) at the frame centre, else
    a 180 deg one (OpenCV's own start). Boards above three times the median
    reprojection RMS are dropped and the calibration repeated until none is
    (while at least 6 boards remain). When the lens found fails the plausibility
    checks of :func:`assess_fit` (``limits``), the calibration restarts from the
    equidistant lenses of :data:`RESTART_FOVS` and keeps the plausible fit that
    uses the most boards, of those the lowest RMS (RMS alone favours a start whose
    rejection dropped good boards); if none is plausible, it starts again with ``consensus`` (below), and
    else returns the first. With ``consensus`` (photos,
    where a folder can hold another camera's shots) the first fit starts from
    :func:`consensus_boards`, and the boards it left out rejoin when the final
    lens reprojects them within three times the median.
    """
    width, height = (size, size) if np.isscalar(size) else (int(size[0]), int(size[1]))
    obj = _object_points(square, pattern)

    def start(fov):
        f0 = max(width, height) / np.deg2rad(fov)
        return np.array([[f0, 0, (width - 1) / 2], [0, f0, (height - 1) / 2], [0, 0, 1.0]])

    first_K = K0 if K0 is not None else start(180.0 if fov_deg is None else fov_deg)
    try:
        if consensus:
            fit = _rejecting_fit(obj, corners, (width, height), first_K,
                                 consensus_boards(obj, corners, (width, height), first_K))
            rejoin = fit.used | (np.nan_to_num(fit.per_board, nan=np.inf) <= 3 * np.median(fit.per_board[fit.used]))
            if (rejoin != fit.used).any():
                fit = _rejecting_fit(obj, corners, (width, height), first_K, rejoin)
        else:
            fit = _rejecting_fit(obj, corners, (width, height), first_K)
        error = None
    except JdrInputError as exc:
        fit, error = None, exc
    if fit is not None and not assess_fit(fit, (width, height), limits):
        return fit
    tried = [fit] if fit is not None else []
    for fov in RESTART_FOVS:
        try:
            tried.append(_rejecting_fit(obj, corners, (width, height), start(fov)))
        except JdrInputError:
            continue
    if not tried:
        raise error
    plausible = [f for f in tried if not assess_fit(f, (width, height), limits)]
    if not plausible and not consensus:
        # Every start diverged with all boards in (a few misdetected ones can pull the first fit
        # beyond rejection): start again from the boards that a least-median-of-squares consensus keeps.
        fit = calibrate_fisheye(corners, (width, height), square, fov_deg, pattern=pattern, K0=K0, limits=limits,
                                consensus=True)
        if not assess_fit(fit, (width, height), limits):
            return fit
    best = preferred_fit(plausible) if plausible else tried[0]
    best.starts = 1 + len(RESTART_FOVS)
    return best


def preferred_fit(fits: list[FisheyeFit]) -> FisheyeFit:
    """Of plausible fits from different starts, the one that uses the most boards; of those, the lowest RMS.

    Reprojection RMS alone prefers a start whose rejection dropped good boards (fewer boards fit
    more closely), and a lens fitted to fewer boards is the less sure one (``results/README.md``,
    "The `default` preset's boards").

    Examples
    --------
    >>> from types import SimpleNamespace as Fit
    >>> fits = [Fit(used=np.r_[np.ones(26, bool), np.zeros(14, bool)], rms=0.121),
    ...         Fit(used=np.r_[np.ones(39, bool), np.zeros(1, bool)], rms=0.124)]
    >>> int(preferred_fit(fits).used.sum())
    39
    """
    return max(fits, key=lambda f: (int(np.count_nonzero(f.used)), -f.rms))


@dataclass(frozen=True)
class QualityLimits:
    """What a calibration must meet to be written as a success (``jdr calibrate``'s quality gate).

    Not tuned on any photo set: a good chessboard calibration reprojects to a
    fraction of a pixel (OpenCV's own fisheye photos 0.26 px, a GoPro set 1.2 px),
    a real lens has square pixels to a percent and its centre near the frame's.

    - ``max_rms_px``: the reprojection RMS over the used boards;
    - ``max_board_rms_px``: any used board's RMS;
    - ``max_aspect``: ``|fx / fy - 1|``;
    - ``max_centre_offset``: the principal point's distance from the frame centre,
      as a fraction of the frame's width (x) and height (y);
    - ``max_map_error_px``: the predicted map error over the image circle
      (:class:`Trust`), the accuracy a rectification needs: above it a warning
      (the fit is plausible, only less sure: a set of 12 real photos predicted
      1.12 px), above ``refuse_map_error_px`` a refusal;
    - ``max_halves_px`` / ``max_halves_ratio``: like with like
      (:class:`datagen.uncertainty.HalvesAgreement`): where both halves of the boards
      have corners, their maps may differ by more than ``max_halves_px`` only while
      that stays within ``max_halves_ratio`` times the difference their own fits
      predict (each half's covariance; a consistent set gives about 1: 1.3 and 1.5
      on the suite's rendered boards and photos). Photos that disagree on the lens
      (crops, zoom modes) fail here (the suite's 12 px crops: 3.92 px apart at 1.10 px
      predicted, 3.6 x). Before jdr 0.3 the difference over the whole view was held
      against the *full* set's prediction (6 x), which refused good real sets: each
      half's prediction is larger, and where one half's boards do not reach its map is
      extrapolated; a whole-view difference the common region does not show is now a
      warning (extrapolated there).
    """

    max_rms_px: float = 2.0
    max_board_rms_px: float = 4.0
    max_aspect: float = 0.05
    max_centre_offset: float = 0.15
    max_map_error_px: float = 1.0
    refuse_map_error_px: float = 3.0
    max_halves_px: float = 1.0
    max_halves_ratio: float = 3.0


def assess_fit(fit: FisheyeFit, size: tuple[int, int], limits: QualityLimits | None = None) -> list[str]:
    """The reasons a fit is implausible (empty when it passes ``limits``)."""
    limits = limits or QualityLimits()
    width, height = size
    K = fit.K
    problems = []
    if fit.rms > limits.max_rms_px:
        problems.append(f"reprojection RMS {fit.rms:.2f} px > {limits.max_rms_px:g} px")
    used_rms = fit.per_board[fit.used]
    if used_rms.size and np.nanmax(used_rms) > limits.max_board_rms_px:
        problems.append(f"a used board at {np.nanmax(used_rms):.2f} px > {limits.max_board_rms_px:g} px")
    aspect = abs(K[0, 0] / K[1, 1] - 1)
    if aspect > limits.max_aspect:
        problems.append(f"fx = {K[0, 0]:.1f} and fy = {K[1, 1]:.1f} differ by {100 * aspect:.0f} % "
                        f"(> {100 * limits.max_aspect:g} %)")
    off_x, off_y = abs(K[0, 2] - (width - 1) / 2) / width, abs(K[1, 2] - (height - 1) / 2) / height
    if max(off_x, off_y) > limits.max_centre_offset:
        problems.append(f"the centre ({K[0, 2]:.1f}, {K[1, 2]:.1f}) is {100 * max(off_x, off_y):.0f} % of the "
                        f"frame from its middle (> {100 * limits.max_centre_offset:g} %)")
    return problems


def _gate(source, fit: FisheyeFit, size, names: list[str], limits: QualityLimits | None, force: bool,
          trust: "Trust") -> str:
    """Refuse an implausible fit (one line naming the worst boards, nothing written) unless ``force``.

    Returns the ``quality`` recorded in the file: ``ok``, or ``forced: <reasons>``.
    """
    limits = limits or QualityLimits()
    problems = assess_fit(fit, size, limits)
    if not trust.expected_px <= limits.refuse_map_error_px:
        problems.append(f"predicted map error {trust.expected_px:.2f} px > {limits.refuse_map_error_px:g} px")
    halves = trust.halves
    if halves is not None and halves.common_rms_px > limits.max_halves_px and \
            halves.common_ratio > limits.max_halves_ratio:
        problems.append(f"two halves of the boards give maps {halves.common_rms_px:.2f} px apart where both have "
                        f"boards (> {limits.max_halves_px:g} px and > {limits.max_halves_ratio:g} x the "
                        f"{halves.common_predicted_px:.2f} px their own fits predict): the photos disagree on the "
                        "lens" + (" (the first and the second half by name: two cameras or lens settings?)"
                                  if halves.split == "in order" else ""))
    if not problems:
        return "ok"
    order = np.argsort(-np.nan_to_num(fit.per_board, nan=np.inf))
    worst = ", ".join(f"{names[k]} ({fit.per_board[k]:.1f} px)" if np.isfinite(fit.per_board[k])
                      else f"{names[k]} (no pose)" for k in order[:3])
    if not force:
        raise JdrInputError(f"{source}: implausible calibration ({'; '.join(problems)}); worst boards {worst}; "
                            "nothing written (--force keeps it)")
    return "forced: " + "; ".join(problems)


@dataclass
class Trust:
    """How far a calibrated map can be trusted (:func:`assess_trust`, :mod:`datagen.uncertainty`).

    ``expected_px`` / ``worst_px``: the predicted map error over the image
    circle (RMS / max, from the fit's covariance); ``cross_validation_px``: the
    RMS difference of the maps of two disjoint halves of the boards (NaN below
    8 boards); ``coverage`` / ``periphery``: the share of the sampled image cells,
    and of its outer third, holding a used corner.
    """

    uncertainty: "object"
    cross_validation_px: float
    coverage: float
    periphery: float
    #: The halves compared like with like (:class:`datagen.uncertainty.HalvesAgreement`), or None below 8 boards.
    halves: "object | None" = None

    @property
    def expected_px(self) -> float:
        """The predicted map error, RMS over the image circle, px."""
        return self.uncertainty.expected_px

    @property
    def worst_px(self) -> float:
        """The predicted map error's largest value over the image circle, px."""
        return self.uncertainty.worst_px

    def warnings(self, limits: QualityLimits | None = None) -> list[str]:
        """What a user should know before trusting the map (``limits``: the gate's, :class:`QualityLimits`)."""
        limits = limits or QualityLimits()
        lines = []
        if limits.max_map_error_px < self.expected_px <= limits.refuse_map_error_px:
            lines.append(f"predicted map error {self.expected_px:.2f} px > {limits.max_map_error_px:g} px: the lens is "
                         "less sure than a rectification needs; add photos, with the board filling more of the "
                         "view and reaching its edge")
        if self.periphery < PERIPHERY_WARNING:
            lines.append(f"the used boards reach {100 * self.periphery:.0f} % of the image's outer third: the map "
                         "there is extrapolated; add photos with the board near the edge of the view")
        if self.cross_validation_px == np.inf:
            lines.append("half of the boards cannot calibrate the lens alone: the fit rests on few good boards")
        elif self.halves is not None and np.isfinite(self.halves.common_ratio) and \
                self.halves.common_ratio > QualityLimits.max_halves_ratio:
            lines.append(f"the two halves of the boards give maps {self.halves.common_rms_px:.3f} px apart where both "
                         f"have boards, {self.halves.common_ratio:.0f} x what their own fits predict "
                         f"({self.halves.common_predicted_px:.3f} px): the corners or the lens model carry errors "
                         "the predicted uncertainty does not include (a lens the 4-term Kannala-Brandt model does "
                         "not fit: try an OCam calibration, ocam:FILE)")
        elif (np.isfinite(self.cross_validation_px)
              and self.cross_validation_px > WHOLE_VIEW_HALVES_RATIO * max(self.expected_px, 0.005)):
            lines.append(f"the two halves of the boards give maps {self.cross_validation_px:.3f} px apart over the "
                         f"whole view but agree where both have boards: the map is extrapolated where only one "
                         "half's boards reach; add photos with the board there")
        return lines

    def summary(self) -> str:
        """The trust in one line, as ``jdr calibrate`` prints it."""
        cv = (f"halves differ by {self.cross_validation_px:.3f} px" if np.isfinite(self.cross_validation_px)
              else "a half of the boards does not calibrate alone" if self.cross_validation_px == np.inf
              else "too few boards to cross-validate")
        return (f"predicted map error {self.expected_px:.3f} px RMS ({self.worst_px:.3f} max) over the image "
                f"circle; {cv}; corners in {100 * self.coverage:.0f} % of the image ({100 * self.periphery:.0f} % "
                "of its outer third)")


#: Above this many times the full set's predicted error, halves that differ over the whole view (but agree
#: where both have boards) are warned of: the map is extrapolated where one half's boards do not reach.
WHOLE_VIEW_HALVES_RATIO = 6.0
#: Below this share of the outer third covered by used corners, ``jdr calibrate`` warns.
PERIPHERY_WARNING = 0.5


def assess_trust(fit: FisheyeFit, corners: list[np.ndarray], square: float, pattern, size, focal_mm: float,
                 sensor_mm: float, calibrated: RectificationMap, mask: np.ndarray) -> Trust:
    """The predicted uncertainty, the cross-validation and the coverage of ``fit`` (``corners`` as fitted)."""
    from .uncertainty import board_coverage, covered_pixels, map_rays, projection_uncertainty, worst_halves

    width, height = size
    obj = _object_points(square, pattern)
    used = np.nonzero(fit.used)[0]
    uncertainty = projection_uncertainty(obj, [corners[k] for k in used], fit.rvecs, fit.tvecs, fit.K, fit.D,
                                         map_size=(width, height), focal_mm=focal_mm, sensor_mm=sensor_mm, mask=mask)
    rays = map_rays(width, height, focal_mm, sensor_mm)

    def fit_half(indices):
        half = np.zeros(len(corners), bool)
        half[indices] = True
        _, K, D, rvecs, tvecs = _fit_once(obj, corners, half, (width, height), fit.K)
        return K, D, rvecs, tvecs, np.nonzero(half)[0]

    def map_of(half):
        return KannalaBrandt(half[0], half[1], width, height).project(rays)

    def std_of(half):
        K, D, rvecs, tvecs, picked = half
        return projection_uncertainty(obj, [corners[k] for k in picked], rvecs, tvecs, K, D,
                                      map_size=(width, height), focal_mm=focal_mm, sensor_mm=sensor_mm,
                                      mask=mask).map_std_px

    def covered_of(half):
        return covered_pixels(np.stack([corners[k] for k in half[4]]), calibrated.map_x, calibrated.map_y,
                              (width, height))

    halves = None
    if used.size >= 8:
        try:
            halves = worst_halves(fit_half, used, map_of, mask, std_of, covered_of)
            cross = halves.rms_px
        except JdrInputError:  # a half too weak to calibrate alone
            cross = float("inf")
    else:
        cross = float("nan")
    coverage = board_coverage(np.stack([corners[k] for k in used]), calibrated.map_x, calibrated.map_y, mask,
                              (width, height))
    return Trust(uncertainty, cross, coverage.cells, coverage.periphery, halves)


def _plot(path, result, size, calibrated: RectificationMap, mask: np.ndarray, title: str) -> None:
    from .uncertainty import plot_trust

    plot_trust(path, result.corners, result.used, size, calibrated.map_x, calibrated.map_y, mask,
               result.trust.uncertainty.map_std_px, title=f"{title}: {result.trust.summary()}")


def _write_trust(handle, trust: Trust) -> None:
    """The ``/uncertainty`` group: the predicted error map and its figures."""
    from .uncertainty import INTRINSICS

    node = handle.create_group("uncertainty")
    node["map_std_px"] = trust.uncertainty.map_std_px
    node["intrinsics_covariance"] = trust.uncertainty.covariance
    node.attrs.update(dict(expected_map_error_px=trust.expected_px, worst_map_error_px=trust.worst_px,
                           residual_sigma_px=trust.uncertainty.sigma_px,
                           cross_validation_px=trust.cross_validation_px, coverage=trust.coverage,
                           periphery_coverage=trust.periphery, intrinsics=",".join(INTRINSICS),
                           method="fit covariance propagated to the map (mrcal's projection uncertainty)"))
    if trust.halves is not None:  # the halves that the gate judged: where both have boards, against their prediction
        node.attrs.update(dict(halves_split=trust.halves.split, halves_common_px=trust.halves.common_rms_px,
                               halves_predicted_px=trust.halves.common_predicted_px,
                               halves_common_share=trust.halves.common_share))


@dataclass(frozen=True)
class _Boards:
    """Detected chessboards: where they come from, one row of corners per image (NaN where none)."""

    source: Path
    files: list[str]
    corners: np.ndarray
    size: tuple[int, int]
    square: float
    pattern: tuple[int, int]

    @property
    def found(self) -> list[int]:
        """The indices of the images whose board was found."""
        return [k for k in range(len(self.files)) if not np.isnan(self.corners[k]).any()]

    def found_corners(self) -> list[np.ndarray]:
        """The corners of the found boards, in order."""
        return [self.corners[k] for k in self.found]


@dataclass(frozen=True)
class _Outputs:
    """What a calibration writes: the HDF5 file, optionally the OpenCV YAML and the trust plot."""

    h5: Path
    yaml: Path | None
    plot: Path | None
    title: str


def _check_outputs(h5, yaml, plot, title: str, *, h5_suffixes=None) -> _Outputs:
    """Refuse an output that cannot be written, before any work."""
    h5 = check_output_file(h5, suffixes=h5_suffixes) if h5_suffixes else check_output_file(h5)
    yaml = None if yaml is None else check_output_file(yaml, suffixes=(".yaml", ".yml", ".xml"))
    plot = None if plot is None else check_output_file(plot, suffixes=(".png",))
    return _Outputs(h5, yaml, plot, title)


def _finish(boards: _Boards, fit: FisheyeFit, maps: dict[str, RectificationMap], mask: np.ndarray, *,
            outputs: _Outputs, focal: float, sensor: float, attrs: tuple[dict, dict], limits, force: bool,
            map_error: tuple[float, float] = (float("nan"), float("nan")), rotated: tuple[str, ...] = (),
            yaml_note: str = "") -> Calibration:
    """What both pipelines do once the lens is fitted.

    Trust (:func:`assess_trust`), the gate (:func:`_gate`: refused unless ``force``,
    nothing written), then ``calibration.h5`` (``maps`` in their order, ``/calibration``
    with ``attrs`` around the board counts, ``/uncertainty``), the plot and the YAML.
    """
    size, found = boards.size, boards.found
    trust = assess_trust(fit, boards.found_corners(), boards.square, boards.pattern, size, focal, sensor,
                         maps["calibrated"], mask)
    quality = _gate(boards.source, fit, size, [boards.files[k] for k in found], limits, force, trust)
    per_board = np.full(len(boards.files), np.nan)
    used = np.zeros(len(boards.files), bool)
    per_board[found] = fit.per_board
    used[found] = fit.used
    unposed = np.zeros(len(boards.files), bool)
    if fit.unposed is not None:
        unposed[found] = fit.unposed
    result = Calibration(fit.K, fit.D, size, fit.rms, per_board, used, boards.corners, list(boards.files), trust,
                         quality, map_error[0], map_error[1], tuple(rotated),
                         unposed=tuple(boards.files[k] for k in np.nonzero(unposed)[0]))
    import h5py

    check_free_space(outputs.h5, sum(m.map_x.nbytes + m.map_y.nbytes for m in maps.values())
                     + result.corners.nbytes + trust.uncertainty.map_std_px.nbytes)
    with atomic_path(outputs.h5) as tmp:
        with h5py.File(tmp, "w") as handle:
            for name, rmap in maps.items():
                write_map_node(handle.create_group(name), rmap)
            _write_calibration_group(handle, result, {**attrs[0], **_board_counts(result), **attrs[1]})
            _write_trust(handle, trust)
    if outputs.plot is not None:
        _plot(outputs.plot, result, size, maps["calibrated"], mask, outputs.title)
    if outputs.yaml is not None:
        from jdr.cameras import write_opencv_yaml

        forced = f"; FORCED past the quality gate: {quality[len('forced: '):]}" if quality != "ok" else ""
        write_opencv_yaml(outputs.yaml, KannalaBrandt(fit.K, fit.D, *size), rms=fit.rms, quality=quality,
                          comment=outputs.title + yaml_note.format(used=int(used.sum()), total=len(boards.files))
                          + forced)
    return result


@dataclass(frozen=True)
class _DatasetLens:
    """What a rendered dataset's manifest says of its camera."""

    size: tuple[int, int]
    fov: float
    focal: float
    sensor: float
    square: float
    lens: object
    pattern: tuple[int, int]


def _dataset_lens(root: Path, manifest: dict) -> _DatasetLens:
    settings = manifest["settings"]
    try:
        size = int(settings["size"])
        return _DatasetLens((size, int(settings.get("height") or size)), float(settings["fov_deg"]),
                            float(settings["focal_mm"]), float(settings["sensor_mm"]), float(settings["square_m"]),
                            lens_from_dict(settings["lens"]) if settings.get("lens") is not None else None,
                            tuple(int(n) - 1 for n in settings.get("board_squares") or BOARD_SQUARES))
    except (KeyError, TypeError, ValueError, JdrInputError) as exc:
        raise JdrInputError(f"{root / 'manifest.json'}: damaged settings ({type(exc).__name__}: {exc}); "
                            "re-render the dataset with 'jdr render'") from None


def _dataset_maps(camera: _DatasetLens, K, D) -> dict[str, RectificationMap]:
    """The calibrated and the exact (analytic) map of a rendered dataset, in the order they are written."""
    width, height = camera.size
    common = dict(fov_deg=camera.fov, focal_mm=camera.focal, sensor_mm=camera.sensor)
    if camera.lens is None and height == width:  # the square equidistant datasets, written as they always were
        ax, ay = analytic_map(width, camera.fov, camera.focal, camera.sensor)
        cx, cy = opencv_map(K, D, width, camera.focal, camera.sensor)
        return {"calibrated": RectificationMap(cx, cy, kind="calibrated", K=K, D=D, **common),
                "analytic": RectificationMap(ax, ay, kind="analytic", **common)}
    lens = camera.lens if camera.lens is not None else Equidistant(width, height, camera.fov)
    analytic = lens_map(lens, focal_mm=camera.focal, sensor_mm=camera.sensor)
    return {"calibrated": _calibrated_map(K, D, camera.size, camera.focal, camera.sensor, circle_of=analytic),
            "analytic": analytic}


def calibrate_dataset(root: str | os.PathLike, *, yaml: str | os.PathLike | None = None, force: bool = False,
                      limits: QualityLimits | None = None, plot: str | os.PathLike | None = None,
                      linear_corners: bool = True) -> Calibration:
    """Calibrate a rendered dataset and write ``calibration.h5``; see the module docstring.

    With ``yaml``, the estimated lens is also written as an OpenCV FileStorage file;
    with ``plot``, the trust figure as a PNG.
    """
    from .manifest import load_manifest

    root = Path(root)
    if not root.is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if root.exists() else 'no such dataset folder'}")
    manifest = load_manifest(root)
    if manifest is None:
        raise JdrInputError(f"{root}: no manifest.json (render the dataset with 'jdr render' first)")
    camera = _dataset_lens(root, manifest)
    files = sorted(p for p in (root / "chessboards").glob("*.png")) if (root / "chessboards").is_dir() else []
    if not files:
        raise JdrInputError(f"{root}: no chessboard images in chessboards/")
    # Outputs are checked only now: a folder that is no dataset is never written to, even by the probe.
    outputs = _check_outputs(root / "calibration.h5", yaml, plot, f"jdr calibrate {root}")
    corners = np.full((len(files), camera.pattern[0] * camera.pattern[1], 2), np.nan)
    for k, path in enumerate(files):
        detected = detect_corners(path, pattern=camera.pattern, linear=linear_corners)
        if detected is not None:
            corners[k] = detected
    boards = _Boards(root, [p.name for p in files], corners, camera.size, camera.square, camera.pattern)
    if len(boards.found) < 4:
        raise JdrInputError(f"{root}: corners found on {len(boards.found)} of {len(files)} boards; need at least 4")
    K0 = None if camera.lens is None else _initial_matrix(camera.lens)
    fit = calibrate_fisheye(boards.found_corners(), camera.size, camera.square, camera.fov, K0=K0,
                            pattern=camera.pattern, limits=limits)
    maps = _dataset_maps(camera, fit.K, fit.D)
    mask = maps["analytic"].mask()
    err = np.hypot(maps["calibrated"].map_x - maps["analytic"].map_x,
                   maps["calibrated"].map_y - maps["analytic"].map_y)[mask]
    map_error = (float(np.sqrt(np.mean(err**2))), float(err.max()))
    result = _finish(boards, fit, maps, mask, outputs=outputs, focal=camera.focal, sensor=camera.sensor,
                     limits=limits, force=force, map_error=map_error,
                     attrs=(dict(map_rms_px=map_error[0], map_max_px=map_error[1]), dict(
                         subpix_half_window=refine_window_for(camera.size[0]),
                         manifest=json.dumps(manifest["identity"]),
                         # written only when not the default, so an sRGB calibration's bytes (its dataset_id) stay
                         **({"corner_values": "linear"} if linear_corners else {}))))
    if (root / "manifest.json").is_file():  # the dataset card now lists the calibration too
        from .card import write_card

        write_card(root, manifest)
    return result


def _write_calibration_group(handle, result, attrs: dict) -> None:
    """Write the ``/calibration`` group.

    The rms, per-board rms, used, corners, files, and ``attrs`` in their order (the order is part of the file's bytes:
    rendered datasets keep the bytes they always had).
    """
    cal = handle.create_group("calibration")
    cal["rms"] = result.rms
    cal["per_board_rms"] = result.per_board_rms
    cal["used"] = result.used
    cal["corners"] = result.corners
    cal["files"] = np.array(result.files, dtype="S")
    cal["status"] = np.array(_statuses(result), dtype="S")
    cal.attrs.update(attrs)
    cal.attrs["quality"] = result.quality


def _statuses(result) -> list[str]:
    """Per board or photo: ``used``, ``unposed``, ``outlier`` or ``not found``.

    ``unposed``: left out because OpenCV cannot initialise its pose; ``outlier``: found, dropped by the rejection.
    """
    found = ~np.isnan(result.corners).any(axis=(1, 2))
    return ["used" if u else "unposed" if name in result.unposed else "outlier" if f else "not found"
            for u, f, name in zip(result.used, found, result.files)]


def _board_counts(result) -> dict:
    found = int((~np.isnan(result.corners).any(axis=(1, 2))).sum())
    return dict(boards_found=found, boards_used=int(result.used.sum()), boards=len(result.files),
                flags="RECOMPUTE_EXTRINSIC|FIX_SKEW|USE_INTRINSIC_GUESS")


def _initial_matrix(lens) -> np.ndarray:
    """A K for ``cv2.fisheye.calibrate`` to start from: the lens's focal length near the axis, at its centre."""
    theta = 0.05
    x, _ = lens.project(np.array([np.sin(theta), 0.0, np.cos(theta)]))
    cx, cy = lens.centre
    f = (float(x) - cx) / theta
    return np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])


def _calibrated_map(K, D, size, focal, sensor, *, circle_of: RectificationMap | None = None) -> RectificationMap:
    """The reverse map of an estimated Kannala-Brandt lens.

    With ``circle_of``, that map's image circle (the sensor is the same, only its lens was estimated).
    """
    width, height = size
    rmap = lens_map(KannalaBrandt(K, D, width, height), focal_mm=focal, sensor_mm=sensor, kind="calibrated")
    if circle_of is not None:
        rmap.radius_px, rmap.centre = circle_of.radius_px, circle_of.centre
    return rmap


def _photo_sizes(files: list[Path]) -> tuple[list[tuple[int, int]], list[str]]:
    """The stored (sensor) size of each photo, and the names of those whose EXIF asks for a rotation."""
    from PIL import Image, UnidentifiedImageError

    sizes, rotated = [], []
    for path in files:
        try:
            with Image.open(path) as image:
                sizes.append(image.size)
                if image.getexif().get(0x0112, 1) not in (1, None):
                    rotated.append(path.name)
        except (OSError, UnidentifiedImageError):
            raise JdrInputError(f"{path}: not a readable image") from None
    return sizes, rotated


def calibrate_images(folder: str | os.PathLike, *, board: tuple[int, int], square: float,
                     out: str | os.PathLike, yaml: str | os.PathLike | None = None, focal_mm: float = 16.0,
                     sensor_mm: float = 36.0, progress: bool = True, min_boards: int = 6, force: bool = False,
                     limits: QualityLimits | None = None, plot: str | os.PathLike | None = None,
                     linear_corners: bool = False) -> Calibration:
    """Calibrate a fisheye camera from a folder of chessboard photographs (``jdr calibrate --images``).

    Every ``.png``/``.jpg``/``.jpeg`` in ``folder`` (all of one size, in the
    sensor's frame: an EXIF rotation is ignored, and said) is searched for the
    ``board = (cols, rows)`` inner corners (``cv2.findChessboardCornersSB``,
    exhaustive, accuracy flag), put in one order (:func:`canonical_order`) and
    refined per corner (:func:`refine_corners`); :func:`calibrate_fisheye`
    gives K, D. A fit that fails :func:`assess_fit` is refused unless ``force``.
    Written: ``out`` (HDF5: ``/calibrated`` map to the ``focal_mm`` pinhole with K,
    D; ``/calibration`` rms, per_board_rms, used, status, corners, files, image size,
    quality; ``/uncertainty``, :func:`assess_trust`) and optionally ``yaml`` (OpenCV
    FileStorage, :func:`jdr.cameras.write_opencv_yaml`).

    Raises
    ------
    JdrInputError
        No photos, unreadable photos, photos of different sizes, a board no photo
        shows, fewer than ``min_boards`` usable photos, or an implausible fit;
        nothing is written then.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise JdrInputError(f"{folder}: {'is not a folder' if folder.exists() else 'no such folder of photos'}")
    outputs = _check_outputs(out, yaml, plot, f"jdr calibrate --images {folder}", h5_suffixes=(".h5", ".hdf5"))
    if not (np.isfinite(square) and square > 0):
        raise JdrInputError(f"--square must be the square's side in metres (> 0), got {square:g}")
    files, size, rotated = _photos(folder)
    boards = _Boards(folder, [p.name for p in files], _photo_corners(files, board, linear_corners, progress,
                                                                      folder.name), size, float(square), board)
    cols, rows = board
    if not boards.found:
        raise JdrInputError(f"{folder}: no photo shows a {cols} x {rows} board (inner corners, as OpenCV's "
                            "patternSize counts them)")
    if len(boards.found) < min_boards:
        raise JdrInputError(f"{folder}: the board was found in {len(boards.found)} of {len(files)} photos; a "
                            f"fisheye calibration needs at least {min_boards}")
    fit = calibrate_fisheye(boards.found_corners(), size, square, pattern=board, limits=limits, consensus=True)
    calibrated = _calibrated_map(fit.K, fit.D, size, focal_mm, sensor_mm)
    return _finish(boards, fit, {"calibrated": calibrated}, calibrated.mask(), outputs=outputs, focal=focal_mm,
                   sensor=sensor_mm, limits=limits, force=force, rotated=tuple(rotated),
                   yaml_note=": {used} of {total} photos",
                   attrs=(dict(image_width=size[0], image_height=size[1]), dict(
                       board=f"{cols}x{rows}", square_m=float(square), subpix_fraction=SUBPIX_FRACTION,
                       source=str(folder), exif_rotation_ignored=",".join(rotated),
                       **({"corner_values": "linear"} if linear_corners else {}))))


def _photos(folder: Path) -> tuple[list[Path], tuple[int, int], list[str]]:
    """The photos of ``folder``, their one size, and those whose EXIF asks for a rotation."""
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise JdrInputError(f"{folder}: no photos (.png, .jpg, .jpeg)")
    sizes, rotated = _photo_sizes(files)
    if len(set(sizes)) > 1:
        odd = next(k for k, s in enumerate(sizes) if s != sizes[0])
        turned = sizes[odd] == sizes[0][::-1]
        raise JdrInputError(f"{files[odd]}: {sizes[odd][0]} x {sizes[odd][1]} px, but {files[0].name} is "
                            f"{sizes[0][0]} x {sizes[0][1]}; one calibration needs photos of one size"
                            + ("; this one was turned by software: use the camera's files as stored (a camera's "
                               "own EXIF rotation is fine)" if turned else ""))
    return files, tuple(sizes[0]), rotated


def _photo_corners(files: list[Path], board: tuple[int, int], linear: bool, progress: bool, name: str) -> np.ndarray:
    """Each photo's refined board corners in one order, ``(photos, points, 2)``, NaN where none is found."""
    from tqdm import tqdm

    cols, rows = board
    corners = np.full((len(files), cols * rows, 2), np.nan)
    for k, path in enumerate(tqdm(files, desc=f"corners {name}", unit="photo", disable=not progress)):
        # the lens is calibrated in the frame the sensor stored: a camera's EXIF rotation is for viewing
        image = decode_image(path, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)
        points = find_board(image, board)
        if points is not None:
            corners[k] = refine_corners(image, canonical_order(points, board), board, linear=linear)
    return corners
