"""Bayer colour filter arrays: mosaicking and per-channel sample masks.

A pattern names the colours of the top-left 2 x 2 tile in row-major order; RGGB
(top-left red) is the benchmark default (``SPEC.md`` section 5).
"""

from __future__ import annotations

import numpy as np

from .errors import JdrInputError

__all__ = ["PATTERNS", "check_pattern", "pattern_tile", "channel_masks", "mosaic", "check_bayer",
           "OPENCV_BAYER_CODES"]

PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")

# OpenCV names Bayer conversions after the second row's second and third pixels,
# so an RGGB sensor is COLOR_BayerBG2RGB (pinned by tests/jdr/test_cfa.py).
OPENCV_BAYER_CODES = {"RGGB": "BG", "BGGR": "RG", "GRBG": "GB", "GBRG": "GR"}

_CHANNEL = {"R": 0, "G": 1, "B": 2}


def check_pattern(pattern: str) -> str:
    """Return the upper-cased pattern or raise :class:`JdrInputError`."""
    name = str(pattern).upper()
    if name not in PATTERNS:
        raise JdrInputError(f"unknown Bayer pattern '{pattern}' (known: {', '.join(PATTERNS)})")
    return name


def pattern_tile(pattern: str) -> np.ndarray:
    """The 2 x 2 tile of channel indices (0 = R, 1 = G, 2 = B)."""
    name = check_pattern(pattern)
    return np.array([_CHANNEL[c] for c in name]).reshape(2, 2)


def channel_masks(shape: tuple[int, int], pattern: str = "RGGB") -> np.ndarray:
    """Boolean masks ``(3, H, W)``: where each of R, G, B is sampled."""
    h, w = shape
    index = np.tile(pattern_tile(pattern), ((h + 1) // 2, (w + 1) // 2))[:h, :w]
    return np.stack([index == c for c in range(3)])


def check_bayer(bayer: np.ndarray, *, source: str = "bayer") -> np.ndarray:
    """Validate a Bayer mosaic and return it as float32 in [0, 1].

    Accepts float (taken as [0, 1]), uint8 or uint16 arrays of shape ``H x W`` with
    even ``H`` and ``W``.
    """
    bayer = np.asarray(bayer)
    if bayer.ndim == 3 and bayer.shape[2] == 1:
        bayer = bayer[..., 0]
    if bayer.ndim != 2:
        raise JdrInputError(f"{source}: a Bayer mosaic has one channel, got shape {bayer.shape}")
    h, w = bayer.shape
    if h < 2 or w < 2 or h % 2 or w % 2:
        raise JdrInputError(f"{source}: Bayer mosaic size must be even, got {w} x {h}")
    if bayer.dtype == np.uint8:
        return bayer.astype(np.float32) / np.float32(255)
    if bayer.dtype == np.uint16:
        return bayer.astype(np.float32) / np.float32(65535)
    if not np.issubdtype(bayer.dtype, np.floating):
        raise JdrInputError(f"{source}: unsupported Bayer dtype {bayer.dtype}")
    if not np.isfinite(bayer).all():
        raise JdrInputError(f"{source}: Bayer mosaic holds NaN or infinite values")
    return bayer.astype(np.float32, copy=False)


def mosaic(rgb: np.ndarray, pattern: str = "RGGB") -> np.ndarray:
    """Sample an RGB image through a Bayer CFA.

    Parameters
    ----------
    rgb : ndarray
        ``H x W x 3`` image (RGB order).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}

    Returns
    -------
    ndarray
        ``H x W`` mosaic of the same dtype.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise JdrInputError(f"mosaic needs an H x W x 3 RGB image, got shape {rgb.shape}")
    h, w = rgb.shape[:2]
    index = np.tile(pattern_tile(pattern), ((h + 1) // 2, (w + 1) // 2))[:h, :w]
    return np.take_along_axis(rgb, index[..., None], axis=2)[..., 0]
