"""Chessboard corners: found, refined to sub-pixel accuracy, put in one order.

:func:`detect_corners` serves rendered boards (a refinement window that scales with
the image), :func:`refine_corners` photographs (a window fitted to each corner's
neighbours); both end in ``cv2.cornerSubPix`` (:func:`subpixel`), on sRGB or on
linear-light values.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from jdr.errors import JdrInputError
from jdr.files import decode_image
from jdr.isp import srgb_decode

from .render import BOARD_SQUARES

__all__ = ["PATTERN", "SUBPIX_FRACTION", "refine_window_for", "detect_corners", "find_board", "linear_light",
           "subpixel", "refine_corners", "canonical_order", "parse_board"]

#: The inner corners of the rendered board (``cols, rows``).
PATTERN = (BOARD_SQUARES[0] - 1, BOARD_SQUARES[1] - 1)
#: The cornerSubPix half-window of a corner in photos, as a fraction of the distance to its nearest
#: grid neighbour. Not tuned on photos: it is the ratio the rendered-board window (size / 128) makes
#: with the board squares it was chosen on (4 px for 13-21 px squares at 512 px).
SUBPIX_FRACTION = 0.25


def refine_window_for(size: int) -> int:
    """The ``cv2.cornerSubPix`` half-window for boards rendered at ``size`` px: ``size / 128``.

    The squares, and the stretch over which a corner is a clean saddle, scale with
    the image; the windows measured at 256 and 512 px are in ``docs/guide/datasets.md``.
    """
    return max(1, int(round(size / 128)))


def detect_corners(path: Path, *, refine_window: int | None = None,
                   pattern: tuple[int, int] = PATTERN, linear: bool = False) -> np.ndarray | None:
    """The 54 inner corners (x, y) of one board image, or None when not found.

    ``cv2.findChessboardCornersSB`` finds the board; ``cv2.cornerSubPix`` over a
    ``(2 w + 1)``-pixel window then refines each corner (``w`` from
    :func:`refine_window_for` unless given; 0 turns the refinement off): it removes
    the bias of about 0.2 px in the principal point that the SB corners carry.
    ``linear`` refines on linear-light values (:func:`subpixel`; ``jdr calibrate
    --corners linear``).
    """
    image = decode_image(path, cv2.IMREAD_GRAYSCALE)
    if refine_window is None:
        refine_window = refine_window_for(max(image.shape))
    corners = find_board(image, pattern)
    if corners is not None:
        corners = canonical_order(corners, pattern)
    if corners is None or not refine_window:
        return corners
    return subpixel(image, corners, refine_window, linear=linear)


_SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


def find_board(image: np.ndarray, pattern: tuple[int, int] = PATTERN) -> np.ndarray | None:
    """The ``pattern`` inner corners ``(N, 2)`` found by ``cv2.findChessboardCornersSB``, or None.

    Exhaustive search, accuracy mode, normalised image.
    """
    found, corners = cv2.findChessboardCornersSB(image, pattern, flags=_SB_FLAGS)
    return corners.reshape(-1, 2).astype(np.float64) if found else None


#: Linear light of each 8-bit sRGB code (:func:`jdr.isp.srgb_decode`).
_LINEAR_OF_CODE = srgb_decode(np.arange(256) / 255.0).astype(np.float32)


def linear_light(image: np.ndarray) -> np.ndarray:
    """An 8-bit sRGB-encoded grey image as float32 linear light in [0, 1] (IEC 61966-2-1's inverse)."""
    return _LINEAR_OF_CODE[image] if image.dtype == np.uint8 else image.astype(np.float32)


def subpixel(image: np.ndarray, corners: np.ndarray, half_window: int, *, linear: bool = False) -> np.ndarray:
    """``cv2.cornerSubPix`` of ``corners`` ``(N, 2)`` over a ``(2 w + 1)``-pixel window.

    With ``linear`` the refinement runs on :func:`linear_light` values. A renderer's pixel filter
    mixes a corner's black and white in linear light, and the sRGB curve then skews each edge's
    profile, while ``cornerSubPix`` assumes a symmetric one; so it is ``jdr calibrate DIR``'s
    default, and photos keep sRGB values unless told (``--corners linear``). The measurements are
    in ``results/calibration_linear_corners*.csv`` and ``docs/guide/datasets.md``.
    """
    source = linear_light(image) if linear else image
    refined = cv2.cornerSubPix(source, np.ascontiguousarray(corners, dtype=np.float32).reshape(-1, 1, 2),
                               (int(half_window), int(half_window)), (-1, -1), _SUBPIX_CRITERIA)
    return refined.reshape(-1, 2).astype(np.float64)


def parse_board(text: str) -> tuple[int, int]:
    """``"COLSxROWS"`` inner corners (OpenCV's patternSize) -> ``(cols, rows)``."""
    import re

    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not match:
        raise JdrInputError(f"--board must be COLSxROWS inner corners (e.g. 9x6), got '{text}'")
    cols, rows = int(match.group(1)), int(match.group(2))
    if cols < 3 or rows < 3:
        raise JdrInputError(f"--board needs at least 3 x 3 inner corners, got {cols} x {rows}")
    return cols, rows


def refine_corners(image: np.ndarray, corners: np.ndarray, pattern: tuple[int, int], *,
                   fraction: float = SUBPIX_FRACTION, linear: bool = False) -> np.ndarray:
    """``cv2.cornerSubPix`` with a half-window fitted to each corner.

    ``fraction`` of the distance to its nearest neighbour on the board grid (a fisheye shrinks squares towards the
    rim, a photo's resolution is anyone's guess), at least 2 px. Corners are refined in groups of equal window.
    """
    cols, rows = pattern
    grid = corners.reshape(rows, cols, 2)
    spacing = np.full((rows, cols), np.inf)
    for axis in (0, 1):
        step = np.linalg.norm(np.diff(grid, axis=axis), axis=-1)
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        before = np.pad(step, pad, constant_values=np.inf)
        pad[axis] = (0, 1)
        after = np.pad(step, pad, constant_values=np.inf)
        spacing = np.minimum(spacing, np.minimum(before, after))
    windows = np.maximum(2, np.round(fraction * spacing)).astype(int).reshape(-1)
    start = corners.reshape(-1, 2).astype(np.float64)
    refined = start.copy()
    for window in np.unique(windows):
        pick = np.nonzero(windows == window)[0]
        refined[pick] = subpixel(image, start[pick], window, linear=linear)
    # a refinement that runs off by more than half its window has found another corner or an edge:
    # keep the SB estimate there (measured: without this, fractions >= 0.35 broke a 150-board calibration)
    runaway = np.linalg.norm(refined - start, axis=1) > 0.5 * windows
    refined[runaway] = start[runaway]
    return refined


def canonical_order(corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """The corners of a board in one order across photos.

    A board of odd x odd inner corners (even x even squares) looks the same
    turned by 180 degrees, so its detected order can start at either end; the
    order kept starts at the end nearer the image's top (then left). Boards
    with an even count have a colour-coded orientation and are left as found.
    (For one camera's calibration either order is a valid board pose; the
    order matters for stereo or hand-eye calibration and for comparing photos.)
    """
    cols, rows = pattern
    if cols % 2 == 0 or rows % 2 == 0:
        return corners
    first, last = corners[0], corners[-1]
    if (last[1], last[0]) < (first[1], first[0]):
        return corners[::-1].copy()
    return corners
