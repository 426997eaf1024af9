"""Sequential baselines: demosaick the whole mosaic, then remap (thesis section 5.1).

Each demosaicker comes from a maintained library; the rectification is
``cv2.remap`` (bilinear by default, as in the thesis).

- ``bilinear``: bilinear demosaicking [colour-demosaicing], the thesis's first baseline.
- ``hql``: Malvar, He and Cutler (2004), "High-quality linear interpolation for
  demosaicing of Bayer-patterned color images", ICASSP; the thesis's HQL [74].
- ``menon2007``: Menon, Andriani and Calvagno (2007), "Demosaicing with directional
  filtering and a posteriori decision", IEEE TIP 16(1).
- ``opencv_ea``: OpenCV's edge-aware demosaicking (``COLOR_Bayer*2RGB_EA``).

References
----------
- ``malvar2004``: H. S. Malvar, L.-W. He, R. Cutler, "High-quality linear interpolation for
  demosaicing of Bayer-patterned color images", ICASSP 2004.
- ``menon2007``: D. Menon, S. Andriani, G. Calvagno, "Demosaicing with directional filtering
  and a posteriori decision", IEEE TIP 16(1), 2007.
- ``colour_demosaicing``: colour-demosaicing, the Colour Developers' demosaicking package.
- ``bradski2000opencv``: G. Bradski, "The OpenCV library", Dr. Dobb's Journal, 2000.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..cfa import OPENCV_BAYER_CODES
from ..maps import check_interpolation, remap
from ._registry import register_method

__all__ = ["DEMOSAICKERS", "demosaick", "opencv_ea_demosaick", "MALVAR_REACH"]


def opencv_ea_demosaick(bayer: np.ndarray, pattern: str) -> np.ndarray:
    """OpenCV edge-aware demosaicking, run at 16 bits to keep precision."""
    code = getattr(cv2, f"COLOR_Bayer{OPENCV_BAYER_CODES[pattern]}2RGB_EA")
    raw = np.round(np.clip(bayer, 0, 1) * 65535).astype(np.uint16)
    return cv2.cvtColor(raw, code).astype(np.float32) / np.float32(65535)


#: The demosaickers by name: colour-demosaicing's three (imported on first use: the package loads
#: ``colour`` and its plotting, seconds of start-up) and OpenCV's edge-aware one.
DEMOSAICKERS = ("bilinear", "malvar2004", "menon2007", "opencv_ea")
_COLOUR_NAMES = {"bilinear": "demosaicing_CFA_Bayer_bilinear", "malvar2004": "demosaicing_CFA_Bayer_Malvar2004",
                 "menon2007": "demosaicing_CFA_Bayer_Menon2007"}


#: The ``warm_up`` of the methods that demosaick with colour-demosaicing (:func:`load_demosaickers`).
WARM_DEMOSAICKERS = "jdr.methods.baselines:load_demosaickers"
#: How far (px) Malvar 2004's 5 x 5 filters read.
MALVAR_REACH = 2


def load_demosaickers() -> None:
    """Import colour-demosaicing now (about 2 s: it loads ``colour``), as the ``warm_up`` of its methods.

    ``jdr bench`` runs it in each worker before timing the first row of a method that
    demosaicks with it, so no row's ``seconds`` holds the import.
    """
    import colour_demosaicing  # noqa: F401


def _demosaicker(algorithm: str):
    if algorithm == "opencv_ea":
        return opencv_ea_demosaick
    import colour_demosaicing

    return getattr(colour_demosaicing, _COLOUR_NAMES[algorithm])


#: Demosaickers that are linear filters of bounded support: the margin (even, so that a tile keeps
#: the pattern's phase) past which a pixel's result does not look.
_LOCAL_SUPPORT = {"bilinear": 2, "malvar2004": 4}
#: Side of the tiles a large mosaic is demosaicked in by those (the result is the same to the bit;
#: tiles that fit in cache are 1.8 times faster at 4096 x 4096 px).
DEMOSAICK_TILE = 512


def demosaick(bayer: np.ndarray, pattern: str = "RGGB", *, algorithm: str = "bilinear") -> np.ndarray:
    """Demosaick a float mosaic to ``H x W x 3`` float32 RGB with a named algorithm."""
    bayer = np.asarray(bayer, dtype=np.float64 if algorithm != "opencv_ea" else np.float32)
    margin, tile = _LOCAL_SUPPORT.get(algorithm), DEMOSAICK_TILE
    if margin is None or max(bayer.shape) <= tile:
        return np.asarray(_demosaicker(algorithm)(bayer, pattern), dtype=np.float32)
    h, w = bayer.shape
    out = np.empty((h, w, 3), np.float32)
    for y in range(0, h, tile):
        for x in range(0, w, tile):
            y0, x0 = max(y - margin, 0), max(x - margin, 0)
            part = _demosaicker(algorithm)(bayer[y0:min(y + tile + margin, h), x0:min(x + tile + margin, w)],
                                           pattern)
            out[y:y + tile, x:x + tile] = part[y - y0:y - y0 + tile, x - x0:x - x0 + tile]
    return out


def _pipeline(algorithm: str):
    def run(bayer, map_x, map_y, *, pattern, sigma=None, interpolation="linear"):
        return remap(demosaick(bayer, pattern, algorithm=algorithm), map_x, map_y, interpolation=interpolation)

    run.__name__ = f"{algorithm}_then_remap"
    run.__doc__ = (f"Demosaick with ``{algorithm}``, then remap with ``interpolation`` "
                   "(``linear`` by default). ``sigma`` is ignored: this pipeline does not denoise.")
    return run


def _check_remap_options(params: dict) -> None:
    if "interpolation" in params:
        check_interpolation(params["interpolation"])


def _register_pipeline(name: str, description: str, reference: str, algorithm: str, cite: tuple[str, ...]) -> None:
    register_method(name, description=description, reference=reference, check_options=_check_remap_options,
                    cite=cite + ("bradski2000opencv",),
                    warm_up=WARM_DEMOSAICKERS if algorithm in _COLOUR_NAMES else "")(_pipeline(algorithm))


_register_pipeline("bilinear", "bilinear demosaick + bilinear remap (thesis baseline)",
                   "thesis section 5.1", "bilinear", ("lan2020thesis", "colour_demosaicing"))
_register_pipeline("hql", "Malvar-He-Cutler 2004 demosaick + bilinear remap (thesis HQL)",
                   "Malvar, He, Cutler, ICASSP 2004", "malvar2004", ("malvar2004", "colour_demosaicing"))
_register_pipeline("menon2007", "Menon 2007 DDFAPD demosaick + bilinear remap",
                   "Menon, Andriani, Calvagno, IEEE TIP 2007", "menon2007", ("menon2007", "colour_demosaicing"))
_register_pipeline("opencv_ea", "OpenCV edge-aware demosaick + bilinear remap",
                   "OpenCV cvtColor COLOR_Bayer*2RGB_EA", "opencv_ea", ())
