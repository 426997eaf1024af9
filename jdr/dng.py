"""Bayer raw files: write a DNG (Adobe DNG 1.4) and read any camera raw through LibRaw.

:func:`write_dng` stores a Bayer mosaic as a minimal valid DNG (one full
resolution CFA image, uncompressed 16-bit, in IFD 0): CFA pattern, black and
white level, the camera's ``ColorMatrix1`` (XYZ to camera, illuminant D65) and
``AsShotNeutral``, written with ``tifffile``. :func:`read_raw` reads DNGs and
other raw files with ``rawpy`` (LibRaw), taking the CFA pattern, the black and
white levels, the as-shot white balance and the colour matrix from the file;
non-Bayer sensors (X-Trans) and linear (demosaicked) DNGs are refused.

Reference: Adobe, "Digital Negative (DNG) Specification", version 1.4.0.0 (2012),
chapter 4 (tags 50706-50778) and the TIFF/EP CFA tags 33421-33422.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from .cfa import check_pattern
from .errors import JdrInputError
from .files import _check_input_file, atomic_path, native_messages
from .isp import DEFAULT_CAMERA, CameraColour

__all__ = ["RawImage", "write_dng", "read_raw"]

_PHOTOMETRIC_CFA = 32803
_CFA_CODES = {"R": 0, "G": 1, "B": 2}


@dataclass
class RawImage:
    """A Bayer raw image normalised to the white level.

    Attributes
    ----------
    bayer : ndarray
        float32 ``H x W`` in [0, 1]: ``(raw - black) / (white - black)``, clipped.
    pattern : str
        The CFA's top-left 2 x 2 tile (``"RGGB"`` ...).
    black_level, white_level : float
    wb_gains : ndarray
        As-shot white-balance multipliers (R, G, B), green = 1.
    camera : CameraColour
        The file's colour matrix (XYZ to camera).
    """

    bayer: np.ndarray
    pattern: str
    black_level: float
    white_level: float
    wb_gains: np.ndarray
    camera: CameraColour

    def process(self, raw_rgb: np.ndarray) -> np.ndarray:
        """The ISP with the file's white balance and colour matrix (:meth:`CameraColour.process`)."""
        return self.camera.process(raw_rgb, wb_gains=self.wb_gains)


def _rationals(values) -> tuple[int, ...]:
    out = []
    for value in values:
        fraction = Fraction(float(value)).limit_denominator(10000)
        out += [fraction.numerator, fraction.denominator]
    return tuple(out)


def write_dng(path: str | os.PathLike, bayer: np.ndarray, *, pattern: str = "RGGB", bits: int = 12,
              black_level: int = 0, camera: CameraColour = DEFAULT_CAMERA, model: str = "jdr simulated camera") -> Path:
    """Write a Bayer mosaic as a DNG, atomically.

    Parameters
    ----------
    bayer : ndarray
        ``H x W`` mosaic, float in [0, 1] (units of the white level; stored as
        ``black + round(x * (2**bits - 1))``) or integer raw values (stored as they are).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
    bits : int
        Bit depth of the sensor: the white level is ``black_level + 2**bits - 1``.
    black_level : int
    camera : CameraColour
        Its matrix becomes ``ColorMatrix1`` (D65) and its neutral ``AsShotNeutral``.
    """
    import tifffile

    pattern = check_pattern(pattern)
    bayer = np.asarray(bayer)
    if bayer.ndim != 2 or bayer.shape[0] % 2 or bayer.shape[1] % 2:
        raise JdrInputError(f"{path}: a DNG needs an H x W mosaic of even size, got shape {bayer.shape}")
    if not 8 <= int(bits) <= 16 or not 0 <= int(black_level) < 2 ** 16 - 2 ** int(bits) + 1:
        raise JdrInputError(f"{path}: bits must be 8-16 and black + 2**bits - 1 must fit 16 bits")
    white = int(black_level) + 2 ** int(bits) - 1
    if np.issubdtype(bayer.dtype, np.floating):
        if not np.isfinite(bayer).all():
            raise JdrInputError(f"{path}: the mosaic holds NaN or infinite values")
        raw = (int(black_level) + np.round(np.clip(bayer, 0.0, 1.0) * (2 ** int(bits) - 1))).astype(np.uint16)
    else:
        if bayer.min() < 0 or bayer.max() > white:
            raise JdrInputError(f"{path}: raw values must lie in [0, {white}]")
        raw = bayer.astype(np.uint16)
    cfa = tuple(_CFA_CODES[c] for c in pattern)
    tags = [
        (33421, "H", 2, (2, 2), True),                        # CFARepeatPatternDim
        (33422, "B", 4, cfa, True),                           # CFAPattern
        (50706, "B", 4, (1, 4, 0, 0), True),                  # DNGVersion
        (50707, "B", 4, (1, 1, 0, 0), True),                  # DNGBackwardVersion
        (50708, "s", 0, model, True),                         # UniqueCameraModel
        (50710, "B", 3, (0, 1, 2), True),                     # CFAPlaneColor
        (50711, "H", 1, 1, True),                             # CFALayout: rectangular
        (50713, "H", 2, (1, 1), True),                        # BlackLevelRepeatDim
        (50714, "I", 1, int(black_level), True),              # BlackLevel
        (50717, "I", 1, white, True),                         # WhiteLevel
        (50721, "2i", 9, _rationals(np.asarray(camera.camera_from_xyz).ravel()), True),  # ColorMatrix1
        (50728, "2I", 3, _rationals(camera.neutral), True),   # AsShotNeutral
        (50778, "H", 1, 21, True),                            # CalibrationIlluminant1: D65
    ]
    path = Path(path)
    with atomic_path(path) as tmp:
        tifffile.imwrite(tmp, raw, photometric=_PHOTOMETRIC_CFA, compression=None, subfiletype=0,
                         extratags=[(271, "s", 0, "jdr", True), (272, "s", 0, model, True)] + tags, metadata=None,
                         software="jdr")
    return path


def read_raw(path: str | os.PathLike) -> RawImage:
    """Read a Bayer raw file (DNG or any LibRaw format) as a :class:`RawImage`.

    Raises
    ------
    JdrInputError
        Missing, truncated or unreadable file; a sensor that is not a 2 x 2 Bayer
        CFA (X-Trans, Foveon) or a linear DNG.
    """
    import rawpy

    path = Path(path)
    _check_input_file(path)
    said: list[str] = []
    try:
        with native_messages() as said, rawpy.imread(str(path)) as raw:
            if raw.raw_type != rawpy.RawType.Flat:
                raise JdrInputError(f"{path}: not a Bayer mosaic (a linear or multi-channel raw: already "
                                    "demosaicked)")
            tile = np.asarray(raw.raw_pattern)
            if tile.shape != (2, 2):
                raise JdrInputError(f"{path}: the sensor's colour filter repeats every {tile.shape[1]} x "
                                    f"{tile.shape[0]} px (e.g. X-Trans), not a 2 x 2 Bayer pattern")
            desc = raw.color_desc.decode()
            pattern = "".join(desc[i] for i in tile.ravel())
            if sorted(pattern) != ["B", "G", "G", "R"]:
                raise JdrInputError(f"{path}: colour filter {pattern} is not a Bayer pattern of R, G, B")
            values = raw.raw_image_visible.astype(np.float32)
            blacks = np.asarray(raw.black_level_per_channel, dtype=np.float64)
            white = float(raw.white_level)
            black = float(blacks.mean())
            gains = np.asarray(raw.camera_whitebalance, dtype=np.float64)[:3]
            rgb_cam = np.asarray(raw.color_matrix, dtype=np.float64)[:3, :3]  # LibRaw's camera -> sRGB
    except JdrInputError:
        raise
    except Exception as exc:  # rawpy's LibRawError family: truncated, unknown, damaged
        # LibRaw prints the cause ("PATH: Unexpected end of file") and raises a generic I/O error.
        causes = [line.split(": ", 1)[-1] for line in said]
        raise JdrInputError(f"{path}: not a readable raw file ({'; '.join(causes)[:100] or type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:100]})") from None
    if values.shape[0] % 2 or values.shape[1] % 2:
        values = values[:values.shape[0] // 2 * 2, :values.shape[1] // 2 * 2]
    if np.ptp(blacks) > 0:  # a black level per CFA position
        per_site = blacks[tile.ravel()]  # LibRaw's black per colour index, on the 2 x 2 tile
        black_map = np.tile(per_site.reshape(2, 2), (values.shape[0] // 2, values.shape[1] // 2))
        values = values - black_map
        black = 0.0
    if white <= black:
        raise JdrInputError(f"{path}: white level {white:g} is not above the black level {black:g}")
    bayer = np.clip((values - black) / (white - black), 0.0, 1.0).astype(np.float32)
    gains = gains / gains[1] if gains[1] > 0 else np.ones(3)
    if not np.isfinite(gains).all() or (gains <= 0).any():
        gains = np.ones(3)
    usable = np.isfinite(rgb_cam).all() and abs(np.linalg.det(rgb_cam)) > 1e-6
    camera = CameraColour.from_rgb_cam(path.stem, rgb_cam, 1.0 / gains) if usable else DEFAULT_CAMERA
    return RawImage(bayer, pattern, black, white, gains, camera)
