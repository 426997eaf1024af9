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

__all__ = ["noise_generator", "awgn"]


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
