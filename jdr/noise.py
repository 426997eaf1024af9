"""Seeded sensor noise on Bayer mosaics (``SPEC.md`` section 5).

Two protocols:

- **srgb** (the thesis's): white Gaussian noise of sigma in 8-bit units (sigma =
  15 means 15 / 255 on [0, 1] intensities) added to the 8-bit sRGB mosaic
  (:func:`awgn`);
- **raw**: Poisson-Gaussian noise on a linear raw mosaic (:func:`poisson_gaussian`,
  Foi et al. 2008), ``z = a * Poisson(y / a) + N(0, b)`` in units of the white
  level, clipped at black (0) and white (1) and quantised to a bit depth. Named
  profiles (:data:`PROFILES`) follow published calibrations; the generalised
  Anscombe transform (:func:`anscombe`) and its exact unbiased inverse
  (:func:`inverse_anscombe`, Makitalo and Foi 2013) let methods made for
  Gaussian noise handle it, and :func:`estimate_poisson_gaussian` recovers
  ``(a, b)`` from one mosaic.

One random stream per (seed, image id, noise): the same triple always gives the
same noise, and different images or noise levels get independent noise.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from .errors import JdrInputError

__all__ = ["noise_generator", "awgn", "estimate_noise_sigma", "PoissonGaussian", "PROFILES", "parse_noise",
           "poisson_gaussian", "anscombe", "inverse_anscombe", "estimate_poisson_gaussian", "NOISE_GRAMMAR"]


def noise_generator(seed: int, image_id: str | int = "", sigma: float = 0.0) -> np.random.Generator:
    """A NumPy generator keyed on ``(seed, image_id, sigma)``.

    The image id is hashed (SHA-256) so that strings such as ``"york/Chair/0001"``
    give stable, platform-independent streams.
    """
    return _generator(seed, f"{image_id}|{float(sigma)!r}")


def _generator(seed: int, label: str) -> np.random.Generator:
    digest = hashlib.sha256(label.encode()).digest()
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


def _haar_blocks(mosaic: np.ndarray, block: int, period: int = 2):
    """Per colour plane of a mosaic.

    The local means and the diagonal Haar details ``(p - q - r + s) / 2`` of every (overlapping) 2 x 2
    neighbourhood, cut into ``block x block`` blocks; yields ``(means, details)``, each ``(blocks, block**2)``.
    The detail cancels smooth signal and has the noise's variance.
    """
    for qy in range(period):
        for qx in range(period):
            sub = mosaic[qy::period, qx::period]
            detail = (sub[:-1, :-1] - sub[:-1, 1:] - sub[1:, :-1] + sub[1:, 1:]) / 2.0
            local = (sub[:-1, :-1] + sub[:-1, 1:] + sub[1:, :-1] + sub[1:, 1:]) / 4.0
            n0, n1 = detail.shape[0] // block, detail.shape[1] // block
            if n0 == 0 or n1 == 0:
                continue

            def blocks(a, n0=n0, n1=n1):
                return a[:n0 * block, :n1 * block].reshape(n0, block, n1, block).swapaxes(1, 2).reshape(n0 * n1, -1)

            yield blocks(local), blocks(detail)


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
    for local_blocks, detail_blocks in _haar_blocks(bayer, block):
        rms.append(np.sqrt((detail_blocks ** 2).mean(axis=1)))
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


# --------------------------------------------------------------------------------------------------------------
# Poisson-Gaussian raw noise
# --------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoissonGaussian:
    """Poisson-Gaussian sensor noise, in units of the white level (Foi et al. 2008, eq. (2)).

    A raw value of true intensity ``y`` in [0, 1] is observed as
    ``z = a * Poisson(y / a) + N(0, b)``, so ``E[z] = y`` and
    ``Var[z] = a y + b``; then clipped to [0, 1] and quantised to ``bits``.

    Parameters
    ----------
    a : float
        Gain of the shot (signal-dependent) term, >= 0; ``a = 0`` is Gaussian noise.
    b : float
        Variance of the read (signal-independent) term, >= 0.
    bits : int
        Bit depth of the quantised raw values (12 by default; 0: not quantised).
    name : str
        The profile's name, or "" for an explicit ``pg:a=...,b=...``.
    """

    a: float
    b: float
    bits: int = 12
    name: str = ""

    def __post_init__(self):
        for key in ("a", "b"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise JdrInputError(f"Poisson-Gaussian noise needs {key} to be a finite number >= 0, got {value}")
        if not (isinstance(self.bits, int) and (self.bits == 0 or 8 <= self.bits <= 16)):
            raise JdrInputError(f"raw bit depth must be 0 (none) or 8-16, got {self.bits}")

    @property
    def spec(self) -> str:
        """The text that :func:`parse_noise` turns back into this model (the ``noise`` column)."""
        if self.name:
            return self.name
        return f"pg:a={self.a:.6g},b={self.b:.6g}" + (f",bits={self.bits}" if self.bits != 12 else "")

    def std(self, y) -> np.ndarray:
        """Noise standard deviation at intensity ``y`` (before clipping and quantisation)."""
        return np.sqrt(self.a * np.clip(np.asarray(y, dtype=np.float64), 0, None) + self.b)

    def equivalent_sigma(self, mosaic: np.ndarray) -> float:
        """The Gaussian sigma, in 8-bit units, with the same mean variance over ``mosaic``.

        ``255 sqrt(a mean(y) + b)``: what a method made for white Gaussian noise is told.
        """
        return float(255.0 * math.sqrt(self.a * max(float(np.mean(mosaic)), 0.0) + self.b))

    def quantisation_included(self) -> "PoissonGaussian":
        """The same model with the quantisation error's variance added to ``b``, and no further quantisation.

        The variance is ``q^2 / 12``, ``q`` the step: what the transform should stabilise.
        """
        if not self.bits:
            return self
        step = 1.0 / (2 ** self.bits - 1)
        return PoissonGaussian(self.a, self.b + step ** 2 / 12.0, 0, self.name)


def _brooks2019(shot: float) -> float:
    """Read-noise variance on the line that Brooks et al. (2019, section 3.1) fitted to the shot noise.

    Fitted to the cameras of the Darmstadt Noise Dataset: ``log(read) = 2.18 log(shot) + 1.20`` (its central
    value).
    """
    return float(math.exp(2.18 * math.log(shot) + 1.20))


#: Named noise profiles. Brooks et al., "Unprocessing images for learned raw denoising" (CVPR 2019),
#: section 3.1, sample the shot gain log-uniformly in [0.0001, 0.012] and the read variance around the
#: line fitted to real sensors' calibrations (:func:`_brooks2019`); these four profiles are its ends and
#: two points between, from bright daylight to a dark scene. 12-bit quantisation (Foi et al. 2008
#: calibrate 12-bit raw data).
PROFILES = {
    "bright": PoissonGaussian(1e-4, _brooks2019(1e-4), 12, "bright"),
    "indoor": PoissonGaussian(1e-3, _brooks2019(1e-3), 12, "indoor"),
    "dim": PoissonGaussian(4e-3, _brooks2019(4e-3), 12, "dim"),
    "dark": PoissonGaussian(1.2e-2, _brooks2019(1.2e-2), 12, "dark"),
}

NOISE_GRAMMAR = (f"a profile ({', '.join(PROFILES)}) or pg:a=GAIN,b=READVAR[,bits=N] "
                 "(in units of the white level)")

def parse_noise(spec) -> PoissonGaussian:
    """A :class:`PoissonGaussian` from a profile name or ``pg:a=...,b=...[,bits=N]``.

    Raises
    ------
    JdrInputError
        Unknown profile, malformed spec, or a negative or non-finite ``a``/``b``.
    """
    if isinstance(spec, PoissonGaussian):
        return spec
    text = str(spec).strip()
    if text.lower() in PROFILES:
        return PROFILES[text.lower()]
    if not text.lower().startswith("pg:"):
        raise JdrInputError(f"unknown noise profile '{text}' (want {NOISE_GRAMMAR})")
    values = {}
    for item in text[3:].split(","):
        key, sep, value = item.strip().partition("=")
        key = key.strip().lower()
        if not sep or key not in ("a", "b", "bits") or key in values:
            raise JdrInputError(f"noise '{text}': '{item.strip()}' is not one of a=, b=, bits= (once each)")
        try:
            values[key] = float(value)
        except ValueError:
            raise JdrInputError(f"noise '{text}': {key}={value.strip()} is not a number") from None
    if "a" not in values or "b" not in values:
        raise JdrInputError(f"noise '{text}': give both a= and b=")
    bits = values.get("bits", 12.0)
    if bits != int(bits):
        raise JdrInputError(f"noise '{text}': bits must be a whole number")
    return PoissonGaussian(values["a"], values["b"], int(bits))


def poisson_gaussian(linear: np.ndarray, noise, seed: int = 0, *, image_id: str | int = "") -> np.ndarray:
    """Add Poisson-Gaussian noise to a linear raw mosaic, clip to [0, 1] and quantise.

    Parameters
    ----------
    linear : ndarray
        Noise-free raw intensities in units of the white level (values above 1
        saturate).
    noise : PoissonGaussian or str
        The model, or a spec for :func:`parse_noise`.
    seed, image_id
        As for :func:`awgn`: one stream per (seed, image id, noise spec).

    Returns
    -------
    ndarray
        float32 mosaic in [0, 1], on the ``2**bits - 1`` grid when ``bits > 0``.
    """
    model = parse_noise(noise)
    y = np.clip(np.asarray(linear, dtype=np.float64), 0.0, None)
    if not np.isfinite(y).all():
        raise JdrInputError("linear mosaic holds NaN or infinite values")
    rng = _generator(seed, f"{image_id}|pg|{model.a!r}|{model.b!r}|{model.bits}")
    z = model.a * rng.poisson(y / model.a).astype(np.float64) if model.a > 0 else y.copy()
    if model.b > 0:
        z += rng.standard_normal(y.shape) * math.sqrt(model.b)
    z = np.clip(z, 0.0, 1.0)
    if model.bits:
        levels = float(2 ** model.bits - 1)
        z = np.round(z * levels) / levels
    return z.astype(np.float32)


def anscombe(z: np.ndarray, noise) -> np.ndarray:
    """The generalised Anscombe transform (Makitalo and Foi 2013, eq. (5)).

    ``f(z) = 2 / a * sqrt(a z + 3/8 a^2 + b)`` (0 where the root is negative):
    Poisson-Gaussian noise of ``(a, b)`` becomes noise of variance close to 1.
    For ``a = 0`` it is ``z / sqrt(b)``.
    """
    model = parse_noise(noise)
    z = np.asarray(z, dtype=np.float64)
    if model.a == 0:
        return z / math.sqrt(model.b) if model.b > 0 else z.copy()
    return 2.0 / model.a * np.sqrt(np.maximum(model.a * z + 0.375 * model.a ** 2 + model.b, 0.0))


@functools.lru_cache(maxsize=32)
def _expected_gat(sigma: float, top: float) -> tuple[np.ndarray, np.ndarray]:
    """``E[f(z) | lambda]`` on a grid of lambda in [0, top] for the normalised model.

    The model is ``z = Poisson(lambda) + N(0, sigma^2)``, ``f(z) = 2 sqrt(z + 3/8 + sigma^2)`` (0 below zero): a
    Poisson sum over k, the trapezoidal rule over the Gaussian (Makitalo and Foi 2013, eq. (7)).
    """
    from scipy.stats import poisson

    lam = np.unique(np.concatenate([np.linspace(0.0, min(top, 4.0), 161),
                                    np.geomspace(4.0, max(top, 4.0), 200)]))
    lam = lam[lam <= top]
    n = np.linspace(-8.0, 8.0, 321) * max(sigma, 1e-9)
    weights = np.exp(-0.5 * (n / max(sigma, 1e-9)) ** 2)
    weights /= weights.sum()
    expected = np.empty_like(lam)
    for i, value in enumerate(lam):
        lo = max(0, int(value - 10 * math.sqrt(value) - 10))
        k = np.arange(lo, int(value + 10 * math.sqrt(value) + 12))
        pk = poisson.pmf(k, value)
        f = 2.0 * np.sqrt(np.maximum(k[:, None] + n[None, :] + 0.375 + sigma ** 2, 0.0))
        expected[i] = pk @ (f @ weights) / pk.sum()
    return lam, expected


#: Above this mean count the closed-form approximation of the exact unbiased inverse
#: (Makitalo and Foi 2013, eq. (12)) differs from the exact one by less than 1e-5 of the signal.
_EXACT_UP_TO = 400.0


def inverse_anscombe(d: np.ndarray, noise) -> np.ndarray:
    """The exact unbiased inverse of :func:`anscombe` (Makitalo and Foi 2013).

    ``d`` is an estimate of ``E[f(z)]`` (a denoised image in the transformed
    domain); the result is the intensity ``y`` whose ``E[f(z) | y]`` equals
    ``d``, which, unlike the algebraic inverse, is unbiased at low counts. The
    expectation is computed exactly (eq. (7): Poisson sum and Gaussian
    integral) up to a mean count of 400 and inverted by interpolation; above it
    the closed-form approximation (eq. (12)) is used, whose error there is
    negligible. Values below ``E[f | y = 0]`` map to 0.
    """
    model = parse_noise(noise)
    d = np.asarray(d, dtype=np.float64)
    if model.a == 0:
        return d * math.sqrt(model.b) if model.b > 0 else d.copy()
    sigma = math.sqrt(model.b) / model.a
    lam, expected = _expected_gat(round(sigma, 6), _EXACT_UP_TO)
    out = np.interp(d, expected, lam, left=0.0)
    high = d > expected[-1]
    if high.any():
        dh = d[high]
        out[high] = (0.25 * dh ** 2 + 0.25 * math.sqrt(1.5) / dh - 1.375 / dh ** 2
                     + 0.625 * math.sqrt(1.5) / dh ** 3 - 0.125 - sigma ** 2)
    return np.maximum(out, 0.0) * model.a


def estimate_poisson_gaussian(raw: np.ndarray, *, block: int = 8, bins: int = 16, percentile: float = 50.0,
                              pattern_period: int = 2) -> tuple[float, float]:
    """Estimate ``(a, b)`` of Poisson-Gaussian noise from one raw mosaic.

    After Foi et al. (2008, section 3): local estimates of mean and noise
    variance on smooth regions, grouped into level sets by intensity, and a fit
    of the variance function ``var(y) = a y + b``. Here the local variance is the
    mean square of the diagonal Haar detail ``(p - q - r + s) / 2`` of each
    colour plane (which cancels smooth signal and has the noise's variance),
    over ``block x block`` blocks; the blocks are split into up to ``bins``
    intensity bins of equal count (at least 40 blocks each); each bin's variance is its
    ``percentile``-th block variance divided by the same percentile of
    ``chi2_n / n``, so texture, which only adds variance, is ignored where at
    least that share of a bin is flat; blocks within 3 standard deviations of
    0 or 1 are dropped (clipping hides noise). ``(a, b)`` come from a weighted
    least-squares line through the bins, held >= 0. Settings chosen on a
    synthetic gradient (seeds 0-2, 20-22); on rendered 256 px fisheye views the
    median error of ``a`` is 9-16 % by noise level (``results/README.md``).

    Returns
    -------
    (float, float)
        ``a`` and ``b`` in units of the white level.
    """
    from scipy.stats import chi2

    raw = np.asarray(raw, dtype=np.float64)
    if raw.ndim != 2:
        raise JdrInputError(f"a raw mosaic has one channel, got shape {raw.shape}")
    means, variances = [], []
    for local_blocks, detail_blocks in _haar_blocks(raw, block, pattern_period):
        spread = local_blocks.max(axis=1) - local_blocks.min(axis=1)
        # a block whose means span more than half the range holds an edge or a steep gradient
        means.append(np.where(spread > 0.5, np.nan, local_blocks.mean(axis=1)))
        variances.append((detail_blocks ** 2).mean(axis=1))
    if not means:
        raise JdrInputError(f"mosaic of {raw.shape[1]} x {raw.shape[0]} is too small to estimate its noise")
    mean, var = np.concatenate(means), np.concatenate(variances)
    keep = np.isfinite(mean) & (var > 0)
    std = np.sqrt(var)
    keep &= (mean - 3 * std > 0) & (mean + 3 * std < 1)
    mean, var = mean[keep], var[keep]
    if mean.size < 80:
        raise JdrInputError("too few unclipped blocks to estimate the noise (the mosaic is saturated or black)")
    n = block * block
    correction = chi2.ppf(percentile / 100.0, n) / n
    bins = int(np.clip(mean.size // 40, 2, bins))  # at least 40 blocks a bin on small mosaics
    edges = np.quantile(mean, np.linspace(0, 1, bins + 1))
    levels, level_vars, counts = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (mean >= lo) & (mean <= hi)
        if inside.sum() < 20:
            continue
        levels.append(float(np.median(mean[inside])))
        level_vars.append(float(np.percentile(var[inside], percentile) / correction))
        counts.append(int(inside.sum()))
    levels, level_vars, counts = np.array(levels), np.array(level_vars), np.array(counts)
    if levels.size < 2 or np.ptp(levels) < 0.02:
        raise JdrInputError("the mosaic's flat regions span too narrow an intensity range to separate a from b")
    # weights: inverse variance of each bin's estimate (var^2 / count), so bright, noisy bins do not dominate
    weights = counts / np.maximum(level_vars, 1e-12) ** 2
    design = np.stack([levels, np.ones_like(levels)], axis=1)
    a, b = np.linalg.lstsq(design * np.sqrt(weights)[:, None], level_vars * np.sqrt(weights), rcond=None)[0]
    if a < 0:
        a, b = 0.0, float(np.average(level_vars, weights=weights))
    if b < 0:
        a, b = float(np.sum(weights * levels * level_vars) / np.sum(weights * levels ** 2)), 0.0
    return float(a), float(b)
