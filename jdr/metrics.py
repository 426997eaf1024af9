"""Image quality metrics on float images in [0, 1] (``SPEC.md`` section 5).

- PSNR, thesis (5.1)-(5.2), with data range 1.
- SSIM as in Wang et al. 2004 (thesis (5.3), ref. [110]): Gaussian window
  sigma = 1.5, population covariance, ``K1 = 0.01, K2 = 0.03``, per channel and
  averaged: the numbers of :func:`skimage.metrics.structural_similarity` with
  ``gaussian_weights=True`` (its 11-tap kernel, truncated at 3.5 sigma, and its
  ``reflect`` border), with the five local moments filtered by OpenCV's separable
  filter (the same to 1e-14).
- Mean CIEDE2000 colour difference (Sharma, Wu and Dalal 2005): the images taken
  as sRGB (D65), converted to CIELAB and compared pixel by pixel, averaged: the
  numbers of :func:`skimage.color.rgb2lab` and :func:`skimage.color.deltaE_ciede2000`
  (to 1e-10), in one compiled pass (``jdr._sharma2005``). It sees the colour
  blotches that PSNR averages away.
- Ring PSNR: PSNR in three rings around the image centre that split the
  rectified image into equal areas (centre, middle, periphery), each intersected
  with the valid mask. The fisheye samples the periphery of the pinhole view
  most sparsely, so that is where rectification methods differ most.

With a mask, the error (PSNR) or the SSIM map (SSIM) is averaged over the masked
pixels only; SSIM is still computed on the whole image so the window sees the
real neighbourhood at the mask border, and, as skimage does, a border of half
the window width is left out.

References
----------
- ``wang2004ssim``: Z. Wang, A. C. Bovik, H. R. Sheikh, E. P. Simoncelli, "Image quality
  assessment: from error visibility to structural similarity", IEEE TIP 13(4), 2004.
- ``sharma2005ciede2000``: G. Sharma, W. Wu, E. N. Dalal, "The CIEDE2000 color-difference formula:
  implementation notes, supplementary test data, and mathematical observations", Color Research &
  Application 30(1), 2005.
- ``vanderwalt2014skimage``: S. van der Walt et al., "scikit-image: image processing in
  Python", PeerJ 2, 2014.
"""

from __future__ import annotations

import functools

import numpy as np

from .errors import JdrInputError

__all__ = ["psnr", "ssim", "ciede2000", "cielab", "ring_masks", "ring_psnr", "RINGS"]

#: The names of :func:`ring_masks`' rings, from the centre out.
RINGS = ("centre", "middle", "periphery")

# Half of skimage's Gaussian window: truncate 3.5 sigma, sigma = 1.5 -> 11 px.
_PAD = (2 * int(3.5 * 1.5 + 0.5) + 1) // 2
#: SSIM's window: skimage's (scipy.ndimage's) Gaussian of sigma 1.5 truncated at its 5 px radius, sum 1.
_WINDOW = np.exp(-0.5 * (np.arange(-_PAD, _PAD + 1) / 1.5) ** 2)
_WINDOW /= _WINDOW.sum()
_C1, _C2 = 0.01 ** 2, 0.03 ** 2  # (K1 L)^2, (K2 L)^2 with data range L = 1


def _check(ref, est, mask):
    ref = np.asarray(ref, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if ref.shape != est.shape:
        raise JdrInputError(f"metric inputs differ in shape: {ref.shape} vs {est.shape}")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != ref.shape[:2]:
            raise JdrInputError(f"mask shape {mask.shape} does not match image {ref.shape[:2]}")
        if not mask.any():
            raise JdrInputError("mask selects no pixel")
    return ref, est, mask


def psnr(ref: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio in dB, data range 1 (5.1).

    Parameters
    ----------
    ref, est : ndarray
        Reference and estimate, same shape (``H x W`` or ``H x W x C``).
    mask : ndarray of bool, optional
        ``H x W`` pixels to include.
    """
    ref, est, mask = _check(ref, est, mask)
    err = (ref - est) ** 2
    mse = float(err[mask].mean() if mask is not None else err.mean())
    return float("inf") if mse == 0 else float(10.0 * np.log10(1.0 / mse))


def ssim(ref: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Structural similarity, Wang et al. 2004 settings (5.3).

    Parameters
    ----------
    ref, est : ndarray
        Reference and estimate, same shape (``H x W`` or ``H x W x 3``).
    mask : ndarray of bool, optional
        ``H x W`` pixels over which the SSIM map is averaged.
    """
    ref, est, mask = _check(ref, est, mask)
    if min(ref.shape[:2]) < 2 * _PAD + 1:
        raise JdrInputError(f"SSIM needs an image of at least {2 * _PAD + 1} x {2 * _PAD + 1} pixels, got {ref.shape}")
    smap = _ssim_map(ref, est)
    if smap.ndim == 3:
        smap = smap.mean(axis=-1)
    # skimage averages the map without a border of half the window; so do we,
    # so that mask=None gives skimage's value.
    inner = np.zeros(smap.shape, dtype=bool)
    inner[_PAD:-_PAD, _PAD:-_PAD] = True
    if mask is not None:
        inner &= mask
        if not inner.any():
            raise JdrInputError("mask selects no pixel away from the image border")
    return float(smap[inner].mean())


def _ssim_map(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Wang et al.'s SSIM at each pixel (and channel), skimage's Gaussian window and border (5.3)."""
    import cv2

    def local_mean(image):
        return cv2.sepFilter2D(image, cv2.CV_64F, _WINDOW, _WINDOW, borderType=cv2.BORDER_REFLECT)

    x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
    ux, uy = local_mean(x), local_mean(y)
    vx, vy, vxy = local_mean(x * x) - ux * ux, local_mean(y * y) - uy * uy, local_mean(x * y) - ux * uy
    return ((2 * ux * uy + _C1) * (2 * vxy + _C2)) / ((ux * ux + uy * uy + _C1) * (vx + vy + _C2))


def ciede2000(ref: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None, *,
              ref_lab: np.ndarray | None = None) -> float:
    """Mean CIEDE2000 colour difference between two sRGB images in [0, 1] (Sharma et al. 2005).

    Parameters
    ----------
    ref, est : ndarray
        ``H x W x 3`` sRGB images (values are clipped to [0, 1] first).
    mask : ndarray of bool, optional
        ``H x W`` pixels to average over.
    ref_lab : ndarray, optional
        :func:`cielab` of ``ref``, when the caller scores many estimates against one
        reference.
    """
    from ._sharma2005 import mean_ciede2000

    ref, est, mask = _check(ref, est, mask)
    if ref.ndim != 3 or ref.shape[2] != 3:
        raise JdrInputError(f"CIEDE2000 needs H x W x 3 RGB images, got shape {ref.shape}")
    if ref_lab is None:
        ref_lab = cielab(ref)
    if mask is not None:  # only the pixels that count: CIEDE2000 is per pixel
        return mean_ciede2000(ref_lab[mask], np.clip(est[mask], 0, 1))
    return mean_ciede2000(ref_lab.reshape(-1, 3), np.clip(est, 0, 1).reshape(-1, 3))


def cielab(image: np.ndarray) -> np.ndarray:
    """CIELAB (D65, 2 degree observer) of an ``H x W x 3`` sRGB image, clipped to [0, 1] first.

    The numbers of :func:`skimage.color.rgb2lab` (to 1e-13), computed as
    :func:`ciede2000` computes its estimate's, so that an image scored against
    itself differs by exactly 0.
    """
    from ._sharma2005 import srgb_to_lab

    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise JdrInputError(f"CIELAB needs an H x W x 3 RGB image, got shape {image.shape}")
    return srgb_to_lab(np.clip(image, 0, 1).reshape(-1, 3)).reshape(image.shape)


def ring_masks(shape: tuple[int, int]) -> np.ndarray:
    """Three boolean masks ``(3, H, W)``: rings around ``((W - 1) / 2, (H - 1) / 2)`` of equal area.

    Pixels are ranked by their distance to the centre and cut at the 1/3 and
    2/3 ranks (ties broken by raster order), so each ring holds a third of the
    image's pixels (``H W / 3``, to one pixel).
    """
    return _ring_masks(int(shape[0]), int(shape[1])).copy()


@functools.lru_cache(maxsize=8)
def _ring_masks(h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    radius = np.hypot(xx - (w - 1) / 2.0, yy - (h - 1) / 2.0).ravel()
    order = np.argsort(radius, kind="stable")
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    ring = np.minimum(rank * 3 // order.size, 2).reshape(h, w)
    return np.stack([ring == k for k in range(3)])


def ring_psnr(ref: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None) -> tuple[float, float, float]:
    """PSNR (5.1) in the centre, middle and periphery rings of :func:`ring_masks`, within ``mask``.

    A ring without a valid pixel gives ``nan``.
    """
    ref, est, mask = _check(ref, est, mask)
    rings = ring_masks(ref.shape[:2])
    if mask is not None:
        rings &= mask
    return tuple(psnr(ref, est, ring) if ring.any() else float("nan") for ring in rings)
