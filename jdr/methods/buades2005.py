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
from ..maps import REMAP_REACH, remap, source_part
from ._options import is_real_number
from ._parallel import in_parts
from ._registry import register_method
from .baselines import MALVAR_REACH, WARM_DEMOSAICKERS, demosaick

__all__ = ["nlm", "nlm_bayer", "denoise_rgb", "nlm_reach", "RGB_TEMPLATE", "BAYER_TEMPLATE"]

#: The template windows (px) of the colour filter (``nlm``, :func:`denoise_rgb`) and of the sub-image one
#: (``nlm_bayer``, whose pixels are two of the mosaic's).
RGB_TEMPLATE, BAYER_TEMPLATE = 7, 3


def nlm_reach(search_window: int, template_window: int) -> int:
    """How many pixels away an output pixel of non-local means reads: half its search window plus half its template."""
    return int(search_window) // 2 + int(template_window) // 2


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
def nlm(bayer, map_x, map_y, *, pattern, sigma=None, h_ratio=0.7, template_window=RGB_TEMPLATE, search_window=21,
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
    # the part of the mosaic the map reads (Malvar's 5 x 5 filters, then non-local means): the same image
    bayer, map_x, map_y = source_part(bayer, map_x, map_y,
                                      margin=MALVAR_REACH + nlm_reach(search_window, template_window) + REMAP_REACH)
    rgb = denoise_rgb(demosaick(bayer, pattern, algorithm="malvar2004"), sigma, h_ratio=h_ratio,
                      template_window=template_window, search_window=search_window)
    return remap(rgb, map_x, map_y, interpolation=interpolation)


def denoise_rgb(rgb, sigma, *, h_ratio=0.7, template_window=RGB_TEMPLATE, search_window=21):
    """OpenCV's colour non-local means at ``h = h_ratio * sigma`` (8-bit units) on an RGB image in [0, 1].

    The image itself (not a copy) where ``h`` is 0.
    """
    h = float(h_ratio) * float(sigma)
    if h <= 0:
        return rgb
    u8 = np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)
    template, search = int(template_window), int(search_window)
    out = in_strips(lambda part: cv2.fastNlMeansDenoisingColored(part, None, h, h, template, search), u8,
                    reach=nlm_reach(search, template))
    return out.astype(np.float32) / np.float32(255.0)


#: Pixels per stripe of OpenCV's own parallel non-local means (``fastNlMeansDenoising``'s ``total / 2^17``).
_OPENCV_STRIPE = 1 << 17


def in_strips(filter_, image: np.ndarray, *, reach: int) -> np.ndarray:
    """``filter_(image)`` computed on strips of rows in OpenCV's threads (``cv2.getNumThreads()``), stitched.

    ``filter_`` is a filter whose output pixel depends on input pixels at most ``reach``
    rows away (non-local means: half its search window plus half its template), so each
    strip, widened by ``reach`` rows on either side, gives exactly the whole image's rows:
    the same image, in parallel where OpenCV's non-local means runs on one core. (OpenCV
    splits it into one stripe per 2^17 pixels, so an image of fewer than that per thread,
    such as the joint solver's pilot, runs on fewer threads than it has.)
    """
    rows = image.shape[0]
    threads = cv2.getNumThreads()
    big = rows * image.shape[1] >= threads * _OPENCV_STRIPE  # OpenCV's own stripes already fill its threads
    count = 1 if big else max(1, min(threads, rows // max(4 * reach, 1)))

    def strip(start: int, stop: int) -> np.ndarray:
        top, bottom = max(0, start - reach), min(rows, stop + reach)
        return filter_(np.ascontiguousarray(image[top:bottom]))[start - top:stop - top]

    parts = in_parts(strip, rows, count)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


@register_method("nlm_bayer", description="OpenCV non-local means on the Bayer sub-images (Buades 2005) + Malvar 2004 "
                 "demosaick + bilinear remap", reference="Buades, Coll, Morel, CVPR 2005", denoises=True,
                 check_options=check_nlm_options,
                 cite=("buades2005", "malvar2004", "colour_demosaicing", "bradski2000opencv"),
                 warm_up=WARM_DEMOSAICKERS)
def nlm_bayer(bayer, map_x, map_y, *, pattern, sigma=None, h_ratio=1.0, template_window=BAYER_TEMPLATE, search_window=21,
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
    # the part of the mosaic the map reads (non-local means on the sub-images reads twice as far, then Malvar)
    bayer, map_x, map_y = source_part(bayer, map_x, map_y, margin=2 * nlm_reach(search_window, template_window) + 1
                                      + MALVAR_REACH + REMAP_REACH)
    if h > 0:
        tile = ((0, 0), (0, 1), (1, 0), (1, 1))  # the four sub-images of the 2 x 2 pattern tile
        planes = np.stack([bayer[qy::2, qx::2] for qy, qx in tile], axis=-1)
        u8 = np.round(np.clip(planes, 0.0, 1.0) * 255.0).astype(np.uint8)
        template, search = int(template_window), int(search_window)
        clean = in_strips(lambda part: cv2.fastNlMeansDenoising(part, None, h, template, search), u8,
                          reach=nlm_reach(search, template))
        bayer = np.empty(bayer.shape, np.float32)
        for q, (qy, qx) in enumerate(tile):
            bayer[qy::2, qx::2] = clean[..., q] / np.float32(255.0)
    rgb = demosaick(bayer, pattern, algorithm="malvar2004")
    return remap(rgb, map_x, map_y, interpolation=interpolation)
