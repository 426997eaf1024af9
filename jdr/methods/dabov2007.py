"""The strongest conventional pipeline we know: demosaick, colour BM3D, remap.

Malvar-He-Cutler (2004) demosaicking, then colour BM3D (Dabov, Foi, Katkovnik
and Egiazarian, "Image denoising by sparse 3-D transform-domain collaborative
filtering", IEEE TIP 16(8), 2007; the colour variant filters in an opponent
colour space: Dabov et al., "Color image denoising via sparse 3D collaborative
filtering with grouping constraint in luminance-chrominance space", ICIP 2007)
at ``noise_factor * sigma``, then a bilinear remap. BM3D comes from the ``bm3d``
package of Tampere University (``pip install -e '.[bm3d]'``), whose licence
allows non-commercial use only; without it the method is listed as unavailable.

The noise factor widens the assumed noise for the demosaicker's output, whose
noise is no longer white and is stronger than the mosaic's (Malvar's kernels mix
and amplify neighbouring samples). The default, 2.0, was chosen on York frames 0006 and 0010 only
(``docs/guide/learned.md``, "Tuning record"). About 25-50 s per 512 x 512 image on one core.

References
----------
- ``dabov2007``: K. Dabov, A. Foi, V. Katkovnik, K. Egiazarian, "Image denoising by sparse
  3-D transform-domain collaborative filtering", IEEE TIP 16(8), 2007.
- ``malvar2004``: H. S. Malvar, L.-W. He, R. Cutler, "High-quality linear interpolation for
  demosaicing of Bayer-patterned color images", ICASSP 2004.
"""

from __future__ import annotations

import importlib.util

import numpy as np

from ..errors import JdrInputError
from ..maps import check_interpolation, remap
from ._options import is_real_number
from ._registry import register_method
from .baselines import demosaick, load_demosaickers

__all__ = ["bm3d_rectify", "bm3d_denoise", "HAVE_BM3D", "DEFAULT_NOISE_FACTOR", "MIN_SIDE"]

# Imported when the method first runs: importing bm3d takes about a second, which every jdr command
# would otherwise pay.
HAVE_BM3D = importlib.util.find_spec("bm3d") is not None

#: ``sigma_psd = noise_factor * sigma / 255`` (see the module docstring for how it was chosen).
DEFAULT_NOISE_FACTOR = 2.0


#: The smallest image side BM3D is given: the bm3d package refuses sides below its 8 px block and
#: crashes the interpreter on an 8 x 8 image (a segmentation fault), so jdr refuses below 16 px.
MIN_SIDE = 16


def bm3d_denoise(rgb: np.ndarray, sigma_psd: float, *, label: str = "bm3d") -> np.ndarray:
    """Colour BM3D of an ``H x W x 3`` image in [0, 1] at noise std ``sigma_psd`` (in [0, 1] units).

    Raises
    ------
    JdrInputError
        A side below :data:`MIN_SIDE` px (checked before the bm3d package sees it).
    """
    h, w = np.shape(rgb)[:2]
    if min(h, w) < MIN_SIDE:
        raise JdrInputError(f"{label}: the image is {w} x {h} px; BM3D needs at least {MIN_SIDE} x {MIN_SIDE} px")
    import bm3d

    return np.asarray(bm3d.bm3d_rgb(np.clip(rgb, 0.0, 1.0).astype(np.float64), float(sigma_psd)), np.float32)


def check_bm3d_options(params: dict) -> None:
    factor = params.get("noise_factor")
    if factor is not None and not (is_real_number(factor) and np.isfinite(factor) and factor > 0):
        raise JdrInputError(f"bm3d: noise_factor must be a finite number > 0, got {factor!r}")
    if "interpolation" in params:
        check_interpolation(params["interpolation"])


def warm_bm3d() -> None:
    """Import colour-demosaicing and bm3d now (``jdr bench`` does, before timing a worker's first row)."""
    load_demosaickers()
    if HAVE_BM3D:
        import bm3d  # noqa: F401


@register_method("bm3d", description="Malvar 2004 demosaick + colour BM3D (Dabov 2007) + bilinear remap",
                 reference="Dabov, Foi, Katkovnik, Egiazarian, IEEE TIP 2007", denoises=True,
                 check_options=check_bm3d_options,
                 cite=("malvar2004", "dabov2007", "colour_demosaicing", "bradski2000opencv"),
                 warm_up="jdr.methods.dabov2007:warm_bm3d", unavailable="" if HAVE_BM3D else "needs the bm3d package: pip install -e '.[bm3d]' "
                                                  "(non-commercial licence)")
def bm3d_rectify(bayer, map_x, map_y, *, pattern, sigma=None, noise_factor=DEFAULT_NOISE_FACTOR,
                 interpolation="linear", noise=None, vst=True):
    """Demosaick (Malvar 2004), denoise with colour BM3D at ``noise_factor * sigma``, remap.

    On raw Poisson-Gaussian noise (``noise``), with ``vst`` through the
    variance-stabilising transform (:func:`jdr.methods._vst.stabilised`), as Makitalo
    and Foi (2013) pair it with BM3D; without, at the equivalent ``sigma``.
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(bm3d_rectify, bayer, map_x, map_y, pattern=pattern, noise=noise,
                          noise_factor=noise_factor, interpolation=interpolation)
    if sigma is None:
        from ..noise import estimate_noise_sigma

        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    rgb = demosaick(bayer, pattern, algorithm="malvar2004")
    if sigma > 0:  # without noise the pipeline is hql exactly
        rgb = bm3d_denoise(rgb, float(noise_factor) * float(sigma) / 255.0)
    return remap(np.asarray(rgb, dtype=np.float32), map_x, map_y, interpolation=interpolation)
