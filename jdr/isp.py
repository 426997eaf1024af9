"""A camera's colour: from scene-linear sRGB to raw sensor values and back (the raw protocol's ISP).

The raw protocol (``jdr bench --protocol raw``) needs what a real camera does
to light before a demosaicker sees it, and one fixed pipeline after it, shared
by every method and by the ground truth:

- :meth:`CameraColour.unprocess`: linear sRGB (Rec.709 primaries, D65) to the
  camera's raw RGB, through the camera's colour matrix, with the white-balance
  gains inverted, so a white surface gives the as-shot neutral (green strongest,
  as on a real sensor). This is the unprocessing of Brooks et al. (2019,
  section 3) without their random draws;
- :meth:`CameraColour.process`: the ISP, raw RGB to display sRGB: white balance,
  the colour matrix back to linear sRGB, clipping to [0, 1], the sRGB tone curve
  (IEC 61966-2-1).

The colour matrix is dcraw's model (Coffin, ``dcraw.c``, ``cam_xyz_coeff``):
``cam_rgb = cam_xyz @ xyz_rgb``, each row normalised to sum 1 (so a white
surface is neutral after white balance), the row sums giving the neutral. The
default camera is the Canon EOS 5D Mark II, ``cam_xyz`` from Adobe's DNG
converter as tabulated in dcraw's ``adobe_coeff`` (D65).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import JdrInputError

__all__ = ["CameraColour", "CAMERAS", "DEFAULT_CAMERA", "XYZ_FROM_SRGB", "srgb_encode", "srgb_decode"]

#: Linear sRGB (Rec.709 primaries, D65 white) to CIE XYZ (IEC 61966-2-1; dcraw's ``xyz_rgb``).
XYZ_FROM_SRGB = np.array([[0.412453, 0.357580, 0.180423],
                          [0.212671, 0.715160, 0.072169],
                          [0.019334, 0.119193, 0.950227]])


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB tone curve (IEC 61966-2-1) on values clipped to [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """The inverse of :func:`srgb_encode`."""
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


@dataclass(frozen=True)
class CameraColour:
    """A camera's colour response: its XYZ-to-camera matrix (a DNG ``ColorMatrix``, D65).

    Attributes
    ----------
    name : str
    camera_from_xyz : ndarray
        3 x 3, the matrix a DNG file stores as ``ColorMatrix1`` (illuminant D65).
    """

    name: str
    camera_from_xyz: np.ndarray = field(repr=False)

    @classmethod
    def from_rgb_cam(cls, name: str, rgb_cam: np.ndarray, neutral: np.ndarray) -> "CameraColour":
        """From the camera-to-sRGB matrix a raw reader gives (LibRaw's ``rgb_cam``) and the neutral."""
        neutral = np.asarray(neutral, dtype=np.float64)
        cam_xyz = np.diag(neutral / neutral.max()) @ np.linalg.inv(rgb_cam) @ np.linalg.inv(XYZ_FROM_SRGB)
        return cls(name, cam_xyz)

    @property
    def camera_from_srgb(self) -> np.ndarray:
        """``cam_rgb`` of dcraw: linear sRGB to white-balanced camera RGB, rows summing to 1."""
        cam_rgb = np.asarray(self.camera_from_xyz, dtype=np.float64) @ XYZ_FROM_SRGB
        return cam_rgb / cam_rgb.sum(axis=1, keepdims=True)

    @property
    def srgb_from_camera(self) -> np.ndarray:
        """The colour correction matrix of the ISP (white-balanced camera RGB to linear sRGB)."""
        return np.linalg.inv(self.camera_from_srgb)

    @property
    def neutral(self) -> np.ndarray:
        """The raw RGB of a white (D65) surface, largest channel 1: a DNG's ``AsShotNeutral``."""
        sums = (np.asarray(self.camera_from_xyz, dtype=np.float64) @ XYZ_FROM_SRGB).sum(axis=1)
        return sums / sums.max()

    @property
    def wb_gains(self) -> np.ndarray:
        """White-balance gains (``1 / neutral``; green is 1)."""
        return 1.0 / self.neutral

    def unprocess(self, linear_srgb: np.ndarray) -> np.ndarray:
        """Linear sRGB ``H x W x 3`` to raw camera RGB (not clipped: a sensor clips later)."""
        rgb = _check_rgb(linear_srgb)
        return (rgb @ self.camera_from_srgb.T) * self.neutral

    def process(self, raw_rgb: np.ndarray, *, wb_gains: np.ndarray | None = None) -> np.ndarray:
        """The ISP: raw camera RGB ``H x W x 3`` to display sRGB in [0, 1].

        White balance, colour matrix, clipping, tone curve; ``wb_gains`` overrides the camera's D65 gains (a
        raw file's as-shot white balance).
        """
        rgb = _check_rgb(raw_rgb)
        gains = self.wb_gains if wb_gains is None else np.asarray(wb_gains, dtype=np.float64)
        return srgb_encode((rgb * gains) @ self.srgb_from_camera.T).astype(np.float32)


def _check_rgb(image) -> np.ndarray:
    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise JdrInputError(f"colour conversion needs an H x W x 3 image, got shape {image.shape}")
    return image


#: Cameras by name. ``cam_xyz`` x 10000 as in dcraw's ``adobe_coeff`` table.
CAMERAS = {
    "canon-5d-mark-ii": CameraColour("Canon EOS 5D Mark II", np.array([[4716, 603, -830],
                                                                      [-7798, 15474, 2480],
                                                                      [-1496, 1937, 6651]]) / 10000.0),
}

DEFAULT_CAMERA = CAMERAS["canon-5d-mark-ii"]
