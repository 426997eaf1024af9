"""Demosaicked photographs through a fisheye map: read upright, resampled without aliasing.

Most fisheye cameras give a JPEG, not a mosaic. A photo is already demosaicked (and
usually denoised and sharpened by the camera), so rectifying it is one resampling:

- :func:`input_kind` tells a photo from a mosaic: a lossy file (JPEG, HEIF, WebP, AVIF)
  is always a photo (lossy compression destroys a mosaic's pattern), a file of three
  channels is a photo, and a one-channel PNG or TIFF stays a mosaic (as ``jdr mosaic``
  and ``jdr render`` write them) unless the caller says ``photo``.
- :func:`read_photo` reads 8- or 16-bit files with their EXIF orientation applied
  (a camera held upright on its side writes the rotation in the file, not the pixels).
- :func:`rectify_photo` samples the photo at the map's points (``linear``, ``cubic``,
  ``lanczos`` or ``nearest``). Where the map *minifies* (more than one sensor pixel per
  output pixel: the centre of a wide target view, a small output) plain interpolation
  aliases, so with ``antialias`` the photo is first low-passed to the local footprint:
  a Gaussian pyramid (level ``k`` a Gaussian of std ``0.5 sqrt(4^k - 1)`` px, the
  footprint of a ``2^k``-px box), each output pixel interpolated between the two levels
  of its footprint ``log2 s`` (``s`` the larger singular value of the map's Jacobian),
  as trilinear MIP-mapping does (Williams 1983). Optionally a denoiser runs before the
  resampling (``nlm``: OpenCV's coloured non-local means; ``ffdnet``: FFDNet, with the
  learned extra).

References
----------
- ``williams1983pyramidal``: L. Williams, "Pyramidal parametrics", SIGGRAPH 1983: the
  level-of-detail interpolation between the levels of an image pyramid.
- ``bradski2000opencv``: ``cv2.remap`` and ``cv2.GaussianBlur``.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .errors import JdrInputError
from .files import decode_image, image_to_float
from .maps import remap

__all__ = ["LOSSY_SUFFIXES", "INPUTS", "INTERPOLATIONS", "DENOISERS", "PHOTO_OPTIONS", "input_kind", "read_photo",
           "map_footprint", "rectify_photo", "check_photo_options", "photo_citations"]

#: Lossy formats: never a mosaic.
LOSSY_SUFFIXES = (".jpg", ".jpeg", ".jpe", ".jfif", ".heic", ".heif", ".avif", ".webp")
INPUTS = ("auto", "mosaic", "photo")
INTERPOLATIONS = ("linear", "cubic", "lanczos", "nearest")
DENOISERS = ("none", "nlm", "ffdnet")
#: The options of :func:`rectify_photo` a named photo pipeline (``photo[key=value,...]``) sets, and their defaults.
PHOTO_OPTIONS = {"interpolation": "linear", "antialias": True, "denoise": "none"}


def input_kind(path: str | os.PathLike, channels: int, requested: str = "auto") -> str:
    """``"photo"`` or ``"mosaic"`` for a file of ``channels`` channels (see the module docstring).

    Raises
    ------
    JdrInputError
        ``requested`` unknown, a lossy file asked to be a mosaic, or a colour file asked to be one.
    """
    if requested not in INPUTS:
        raise JdrInputError(f"--input must be one of {', '.join(INPUTS)}, got {requested!r}")
    lossy = Path(path).suffix.lower() in LOSSY_SUFFIXES
    if requested == "mosaic":
        if lossy:
            raise JdrInputError(f"{path}: a lossy {Path(path).suffix} file cannot hold a Bayer mosaic (its "
                                "compression mixes neighbouring samples); give the PNG, TIFF or raw file")
        if channels != 1:
            raise JdrInputError(f"{path}: a Bayer mosaic has one channel, this image has {channels}")
        return "mosaic"
    if requested == "photo" or lossy or channels != 1:
        return "photo"
    return "mosaic"


def read_photo(path: str | os.PathLike) -> np.ndarray:
    """A photo as float32 in [0, 1], upright (EXIF orientation applied): ``H x W x 3`` RGB or ``H x W`` gray.

    8- and 16-bit files; an alpha channel is dropped.
    """
    image = decode_image(path, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)  # applies the EXIF orientation
    photo = image_to_float(image, path)
    return np.ascontiguousarray(photo[..., 0]) if photo.ndim == 3 and photo.shape[2] < 3 else photo


def map_footprint(map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """Sensor pixels per output pixel at each output pixel: the larger singular value of the map's Jacobian.

    Finite differences (one-sided at the border); NaN where the map is.
    """
    mx, my = np.asarray(map_x, np.float64), np.asarray(map_y, np.float64)
    gxx, gxy = np.gradient(mx, axis=1), np.gradient(mx, axis=0)
    gyx, gyy = np.gradient(my, axis=1), np.gradient(my, axis=0)
    # singular values of [[gxx, gxy], [gyx, gyy]]: sqrt of the eigenvalues of J^T J
    a, b, c = gxx ** 2 + gyx ** 2, gxx * gxy + gyx * gyy, gxy ** 2 + gyy ** 2
    half_trace, det = (a + c) / 2, a * c - b ** 2
    return np.sqrt(half_trace + np.sqrt(np.maximum(half_trace ** 2 - det, 0.0))).astype(np.float32)


def rectify_photo(photo: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, interpolation: str = "linear",
                  antialias: bool = True, denoise: str = "none", sigma: float | None = None,
                  device: str = "auto") -> np.ndarray:
    """The rectified photo (float32, the photo's channels): optional denoise, then the (anti-aliased) resampling.

    Parameters
    ----------
    photo : ndarray
        ``H x W x 3`` or ``H x W``, in [0, 1].
    map_x, map_y : ndarray
        The reverse map, output ``h x w`` -> photo pixel coordinates (NaN or outside: black).
    interpolation : {"linear", "cubic", "lanczos", "nearest"}
    antialias : bool
        Low-pass where the map minifies (module docstring); the result is the plain
        interpolation wherever the footprint is at most one pixel.
    denoise : {"none", "nlm", "ffdnet"}
        A denoiser before the resampling, told ``sigma`` (8-bit units; needed).
    """
    if interpolation not in INTERPOLATIONS:
        raise JdrInputError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}")
    if denoise not in DENOISERS:
        raise JdrInputError(f"--denoise must be one of {', '.join(DENOISERS)}, got {denoise!r}")
    if denoise != "none" and (sigma is None or not (np.isfinite(sigma) and sigma > 0)):
        raise JdrInputError(f"--denoise {denoise} needs the photo's noise level: --sigma (8-bit units, > 0)")
    image = np.asarray(photo, np.float32)
    if denoise != "none":
        image = _denoise(image, denoise, float(sigma), device)
    map_x, map_y = np.asarray(map_x, np.float32), np.asarray(map_y, np.float32)
    out = remap(image, map_x, map_y, interpolation=interpolation)
    if not antialias:
        return out
    footprint = map_footprint(map_x, map_y)
    level = np.log2(np.maximum(np.nan_to_num(footprint, nan=1.0), 1.0))
    top = int(np.ceil(level.max())) if level.size else 0
    if top == 0:
        return out
    below = out
    for k in range(1, top + 1):
        std = 0.5 * np.sqrt(4.0 ** k - 1.0)
        above = remap(cv2.GaussianBlur(image, (0, 0), std, borderType=cv2.BORDER_REFLECT), map_x, map_y,
                      interpolation=interpolation)
        weight = np.clip(level - (k - 1), 0.0, 1.0)  # 0 at level <= k - 1, 1 at level >= k
        if out.ndim == 3:
            weight = weight[..., None]
        band = level > k - 1
        out = np.where(band if out.ndim == 2 else band[..., None], (1 - weight) * below + weight * above, out)
        below = above
    return out


def _denoise(image: np.ndarray, denoiser: str, sigma: float, device: str) -> np.ndarray:
    gray = image.ndim == 2
    rgb = np.repeat(image[..., None], 3, axis=2) if gray else image
    if denoiser == "nlm":
        from .methods.buades2005 import denoise_rgb

        out = denoise_rgb(rgb, sigma)
    else:
        from .methods.zhang2018 import ffdnet_denoise

        out = ffdnet_denoise(rgb, sigma / 255.0, device=device)
    out = np.clip(np.asarray(out, np.float32), 0.0, 1.0)
    return out.mean(axis=2) if gray else out


def check_photo_options(params: dict, *, label: str = "photo") -> dict:
    """The options of a photo pipeline (:data:`PHOTO_OPTIONS`), checked, with the defaults filled in.

    Raises
    ------
    JdrInputError
        An unknown option, or a value that is not one of the option's choices (one line naming ``label``).
    """
    unknown = sorted(set(params) - set(PHOTO_OPTIONS))
    if unknown:
        raise JdrInputError(f"{label}: unknown option {unknown[0]!r} (options: {', '.join(PHOTO_OPTIONS)})")
    options = {**PHOTO_OPTIONS, **params}
    for key, choices in (("interpolation", INTERPOLATIONS), ("denoise", DENOISERS)):
        if options[key] not in choices:
            raise JdrInputError(f"{label}: {key} must be one of {', '.join(choices)}, got {options[key]!r}")
    if not isinstance(options["antialias"], (bool, np.bool_)):
        raise JdrInputError(f"{label}: antialias must be true or false, got {options['antialias']!r}")
    options["antialias"] = bool(options["antialias"])
    return options


def photo_citations(options: dict) -> tuple[str, ...]:
    """The works a photo pipeline of ``options`` (:func:`check_photo_options`) rests on: keys of :mod:`jdr.citations`."""
    keys = ["bradski2000opencv"] + (["williams1983pyramidal"] if options.get("antialias", True) else [])
    keys += {"nlm": ["buades2005"], "ffdnet": ["zhang2018ffdnet", "kair_ffdnet_weights", "paszke2019pytorch"]
             }.get(options.get("denoise", "none"), [])
    return tuple(keys)
