"""Image quality metrics on float images in [0, 1] (``SPEC.md`` section 5).

- PSNR, thesis (5.1)-(5.2), with data range 1.
- SSIM as in Wang et al. 2004 (thesis (5.3), ref. [110]): Gaussian window
  sigma = 1.5, population covariance, ``K1 = 0.01, K2 = 0.03``, computed per channel
  by :func:`skimage.metrics.structural_similarity` and averaged.

With a mask, the error (PSNR) or the SSIM map (SSIM) is averaged over the masked
pixels only; SSIM is still computed on the whole image so the window sees the
real neighbourhood at the mask border, and, as skimage does, a border of half
the window width is left out.
"""

from __future__ import annotations

import numpy as np
from skimage.metrics import structural_similarity

from .errors import JdrInputError

__all__ = ["psnr", "ssim"]

# Half of skimage's Gaussian window: truncate 3.5 sigma, sigma = 1.5 -> 11 px.
_PAD = (2 * int(3.5 * 1.5 + 0.5) + 1) // 2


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
    channel_axis = -1 if ref.ndim == 3 else None
    _, smap = structural_similarity(ref, est, data_range=1.0, channel_axis=channel_axis, gaussian_weights=True,
                                    sigma=1.5, use_sample_covariance=False, full=True)
    if smap.ndim == 3:
        smap = smap.mean(axis=-1)
    # skimage averages the map without a border of half the window; so do we,
    # so that mask=None gives exactly skimage's value.
    inner = np.zeros(smap.shape, dtype=bool)
    inner[_PAD:-_PAD, _PAD:-_PAD] = True
    if mask is not None:
        inner &= mask
        if not inner.any():
            raise JdrInputError("mask selects no pixel away from the image border")
    return float(smap[inner].mean())
