"""Seeded sensor noise on Bayer mosaics (``SPEC.md`` section 5).

Sigma is in 8-bit units, as in the thesis's tables (sigma = 15 means 15 / 255 on
[0, 1] intensities). One random stream per (seed, image id, sigma): the same
triple always gives the same noise, and different images or sigmas get
independent noise.
"""

from __future__ import annotations

import hashlib

import numpy as np

from .errors import JdrInputError

__all__ = ["noise_generator", "awgn", "estimate_noise_sigma"]


def noise_generator(seed: int, image_id: str | int = "", sigma: float = 0.0) -> np.random.Generator:
    """A NumPy generator keyed on ``(seed, image_id, sigma)``.

    The image id is hashed (SHA-256) so that strings such as ``"york/Chair/0001"``
    give stable, platform-independent streams.
    """
    digest = hashlib.sha256(f"{image_id}|{float(sigma)!r}".encode()).digest()
    key = [int(seed) & 0xFFFFFFFF, int(seed) >> 32 & 0xFFFFFFFF] + \
        [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    return np.random.default_rng(np.random.SeedSequence(key))


def awgn(bayer: np.ndarray, sigma: float, seed: int = 0, *, image_id: str | int = "",
         clip: bool = True) -> np.ndarray:
    """Add white Gaussian noise of standard deviation ``sigma / 255`` to a mosaic.

    Parameters
    ----------
    bayer : ndarray
        Float mosaic in [0, 1].
    sigma : float
        Noise standard deviation in 8-bit units (>= 0).
    seed : int
        Experiment seed.
    image_id : str or int
        Identifies the image, so each image gets its own stream.
    clip : bool
        Clip the result to [0, 1], as a sensor saturates.

    Returns
    -------
    ndarray
        float32 noisy mosaic.
    """
    sigma = float(sigma)
    if not np.isfinite(sigma) or sigma < 0:
        raise JdrInputError(f"noise sigma must be a finite number >= 0, got {sigma}")
    bayer = np.asarray(bayer, dtype=np.float32)
    if sigma == 0:
        return bayer.copy()
    rng = noise_generator(seed, image_id, sigma)
    noisy = bayer + rng.standard_normal(bayer.shape, dtype=np.float32) * np.float32(sigma / 255.0)
    return np.clip(noisy, 0.0, 1.0) if clip else noisy


def estimate_noise_sigma(bayer: np.ndarray, map_x: np.ndarray | None = None, map_y: np.ndarray | None = None,
                         *, block: int = 8, percentile: float = 10.0) -> float:
    """Estimate the AWGN sigma of a mosaic, in 8-bit units, from its flattest blocks.

    The block-variance method (Lee and Hoppel 1989; Shin et al. 2005): on each of
    the four sub-images (whose noise is independent), the diagonal Haar detail
    ``(a - b - c + d) / 2`` of every 2 x 2 neighbourhood has the noise's standard
    deviation and cancels smooth signal; its RMS is taken over ``block x block``
    blocks, blocks whose local means come within 3 sigma of 0 or 1 (where clipping
    hides noise) are dropped, and the ``percentile``-th block RMS is divided by the
    same percentile of ``sqrt(chi2_n / n)``, which makes it unbiased when at least
    that share of blocks is flat. With a map, only the Bayer region the map reads
    is used. Texture everywhere (no flat tenth of the image) biases it upwards.
    """
    from scipy.stats import chi2

    bayer = np.asarray(bayer, dtype=np.float64)
    h, w = bayer.shape
    if map_x is not None and map_y is not None:
        x0 = int(np.clip(np.floor(np.min(map_x)) - 2, 0, w)) // 2 * 2
        x1 = int(np.clip(np.ceil(np.max(map_x)) + 3, 0, w))
        y0 = int(np.clip(np.floor(np.min(map_y)) - 2, 0, h)) // 2 * 2
        y1 = int(np.clip(np.ceil(np.max(map_y)) + 3, 0, h))
        if x1 - x0 >= 4 * block and y1 - y0 >= 4 * block:
            bayer = bayer[y0:y1, x0:x1]
    rms, lows, highs = [], [], []
    for qy in (0, 1):
        for qx in (0, 1):
            sub = bayer[qy::2, qx::2]
            detail = (sub[:-1, :-1] - sub[:-1, 1:] - sub[1:, :-1] + sub[1:, 1:]) / 2.0
            local = (sub[:-1, :-1] + sub[:-1, 1:] + sub[1:, :-1] + sub[1:, 1:]) / 4.0
            n0, n1 = detail.shape[0] // block, detail.shape[1] // block
            if n0 == 0 or n1 == 0:
                continue

            def blocks(a):
                return a[:n0 * block, :n1 * block].reshape(n0, block, n1, block).swapaxes(1, 2).reshape(n0 * n1, -1)

            local_blocks = blocks(local)
            rms.append(np.sqrt((blocks(detail) ** 2).mean(axis=1)))
            lows.append(local_blocks.min(axis=1))
            highs.append(local_blocks.max(axis=1))
    if not rms:
        raise JdrInputError(f"mosaic of {w} x {h} is too small to estimate its noise")
    rms, lows, highs = np.concatenate(rms), np.concatenate(lows), np.concatenate(highs)
    first = np.percentile(rms, percentile)
    unclipped = (lows > 3 * first) & (highs < 1 - 3 * first)
    if unclipped.sum() >= 20:
        rms = rms[unclipped]
    n = block * block
    return float(np.percentile(rms, percentile) / np.sqrt(chi2.ppf(percentile / 100.0, n) / n) * 255.0)
