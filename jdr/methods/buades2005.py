"""A strong conventional baseline that denoises: demosaick, non-local means, remap.

The thesis compares only with pipelines that do not denoise, which flatters any
smoothing method (``SPEC.md`` section 5). This pipeline demosaicks with
Malvar-He-Cutler (2004), denoises the RGB image with OpenCV's non-local means
(Buades, Coll and Morel, "A non-local algorithm for image denoising", CVPR 2005;
``cv2.fastNlMeansDenoisingColored``, which filters luminance and colour in CIELAB),
then rectifies with a bilinear remap.

The filter strength follows the noise level: ``h = h_ratio * sigma`` (8-bit
units) for luminance and colour, ``h_ratio = 0.7`` chosen on York frame 0006 of
each scene (0.6-0.8 are within 0.2 dB at sigma 5 and 15), 7 px template and 21 px
search windows (OpenCV's recommendation). Without ``sigma`` the noise is
estimated from the mosaic; at sigma = 0 no denoising happens (the result is ``hql``).

References
----------
- ``buades2005``: A. Buades, B. Coll, J.-M. Morel, "A non-local algorithm for image denoising",
  CVPR 2005.
- ``malvar2004``: H. S. Malvar, L.-W. He, R. Cutler, ICASSP 2004 (the demosaicker before the
  filter).
- ``bradski2000opencv``: OpenCV's ``fastNlMeansDenoisingColored`` and ``fastNlMeansDenoising``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import JdrInputError
from ..maps import remap
from ._options import is_real_number
from ._registry import register_method
from .baselines import WARM_DEMOSAICKERS, demosaick

__all__ = ["nlm", "nlm_bayer", "denoise_rgb"]


def check_nlm_options(params: dict) -> None:
    """OpenCV's non-local means needs odd windows and a strength >= 0."""
    for name in ("template_window", "search_window"):
        value = params.get(name)
        if value is not None and not (is_real_number(value) and isinstance(value, (int, np.integer))
                                      and value >= 1 and value % 2 == 1):
            raise JdrInputError(f"nlm: {name} must be an odd integer >= 1, got {value!r}")
    ratio = params.get("h_ratio")
    if ratio is not None and not (is_real_number(ratio) and np.isfinite(ratio) and ratio >= 0):
        raise JdrInputError(f"nlm: h_ratio must be a finite number >= 0, got {ratio!r}")
    if "interpolation" in params:
        from ..maps import check_interpolation

        check_interpolation(params["interpolation"])


@register_method("nlm", description="Malvar 2004 demosaick + OpenCV non-local means (Buades 2005) + bilinear remap",
                 reference="Buades, Coll, Morel, CVPR 2005", denoises=True, check_options=check_nlm_options,
                 cite=("malvar2004", "buades2005", "colour_demosaicing", "bradski2000opencv"),
                 warm_up=WARM_DEMOSAICKERS)
def nlm(bayer, map_x, map_y, *, pattern, sigma=None, h_ratio=0.7, template_window=7, search_window=21,
        interpolation="linear", noise=None, vst=True):
    """Demosaick (Malvar 2004), denoise with non-local means at ``h = h_ratio * sigma``, remap.

    On raw Poisson-Gaussian noise (``noise``), with ``vst`` the whole pipeline runs in
    the variance-stabilised domain (:func:`jdr.methods._vst.stabilised`); without, at
    the equivalent ``sigma``.
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(nlm, bayer, map_x, map_y, pattern=pattern, noise=noise, h_ratio=h_ratio,
                          template_window=template_window, search_window=search_window,
                          interpolation=interpolation)
    if sigma is None:
        from ..noise import estimate_noise_sigma

        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    rgb = denoise_rgb(demosaick(bayer, pattern, algorithm="malvar2004"), sigma, h_ratio=h_ratio,
                      template_window=template_window, search_window=search_window)
    return remap(rgb, map_x, map_y, interpolation=interpolation)


def denoise_rgb(rgb, sigma, *, h_ratio=0.7, template_window=7, search_window=21):
    """OpenCV's colour non-local means at ``h = h_ratio * sigma`` (8-bit units) on an RGB image in [0, 1].

    The image itself (not a copy) where ``h`` is 0.
    """
    h = float(h_ratio) * float(sigma)
    if h <= 0:
        return rgb
    u8 = np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)
    out = cv2.fastNlMeansDenoisingColored(u8, None, h, h, int(template_window), int(search_window))
    return out.astype(np.float32) / np.float32(255.0)


@register_method("nlm_bayer", description="OpenCV non-local means on the Bayer sub-images (Buades 2005) + Malvar 2004 "
                 "demosaick + bilinear remap", reference="Buades, Coll, Morel, CVPR 2005", denoises=True,
                 check_options=check_nlm_options,
                 cite=("buades2005", "malvar2004", "colour_demosaicing", "bradski2000opencv"),
                 warm_up=WARM_DEMOSAICKERS)
def nlm_bayer(bayer, map_x, map_y, *, pattern, sigma=None, h_ratio=1.0, template_window=3, search_window=21,
              interpolation="linear", noise=None, vst=True):
    """Denoise the mosaic before demosaicking: non-local means on its four sub-images, then Malvar, remap.

    The four half-resolution sub-images (R, G1, G2, B of an RGGB tile) are one
    4-channel image to ``cv2.fastNlMeansDenoising`` (patch distances over all four,
    ``h = h_ratio * sigma``), where the noise is still white and at its own level,
    rather than after demosaicking, which amplifies it and correlates it between
    neighbours and colours. The template and ``h_ratio`` were chosen on York frames
    0006 and 0010 only (``docs/guide/learned.md``, "Tuning record"). Without noise
    (``sigma = 0``) the result is ``hql``.
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(nlm_bayer, bayer, map_x, map_y, pattern=pattern, noise=noise, h_ratio=h_ratio,
                          template_window=template_window, search_window=search_window,
                          interpolation=interpolation)
    if sigma is None:
        from ..noise import estimate_noise_sigma

        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    h = float(h_ratio) * float(sigma)
    if h > 0:
        tile = ((0, 0), (0, 1), (1, 0), (1, 1))  # the four sub-images of the 2 x 2 pattern tile
        planes = np.stack([bayer[qy::2, qx::2] for qy, qx in tile], axis=-1)
        u8 = np.round(np.clip(planes, 0.0, 1.0) * 255.0).astype(np.uint8)
        clean = cv2.fastNlMeansDenoising(u8, None, h, int(template_window), int(search_window))
        bayer = np.empty(bayer.shape, np.float32)
        for q, (qy, qx) in enumerate(tile):
            bayer[qy::2, qx::2] = clean[..., q] / np.float32(255.0)
    rgb = demosaick(bayer, pattern, algorithm="malvar2004")
    return remap(rgb, map_x, map_y, interpolation=interpolation)
