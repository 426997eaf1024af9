"""The mean CIEDE2000 colour difference, compiled (numba): one pass over the pixels.

The numbers of :func:`skimage.color.rgb2lab` (sRGB, D65, 2 degree observer, the
constants taken from scikit-image) followed by :func:`skimage.color.deltaE_ciede2000`
(``kL = kC = kH = 1``), which write each step as a whole-image NumPy array and
call 15 transcendental functions a pixel. Here each pixel runs every step at once,
and the four cosines of the mean hue in (15) come from one cosine and one sine by
the double- and triple-angle formulas (``hypot`` as a square root): the same
differences to 1e-13 (``tests/jdr/test_metrics.py`` holds it to skimage's values and
to Sharma et al.'s Table 1). Importing this module imports
numba and compiles the kernels, or loads them from numba's on-disk cache.

References
----------
- ``sharma2005ciede2000``: G. Sharma, W. Wu, E. N. Dalal, "The CIEDE2000 color-difference
  formula: implementation notes, supplementary test data, and mathematical observations",
  Color Research & Application 30(1), 2005, equations (1)-(22).
"""

from __future__ import annotations

import numba
import numpy as np
from skimage.color.colorconv import xyz_from_rgb, xyz_tristimulus_values

__all__ = ["mean_ciede2000", "srgb_to_lab"]

_MATRIX = np.ascontiguousarray(xyz_from_rgb, dtype=np.float64)
_WHITE = np.asarray(xyz_tristimulus_values(illuminant="D65", observer="2"), dtype=np.float64)
#: cos and sin of the angles of (15): 30, 6 and 63 degrees.
_ANGLES = np.array([f(np.deg2rad(d)) for d in (30.0, 6.0, 63.0) for f in (np.cos, np.sin)])


def mean_ciede2000(lab: np.ndarray, rgb: np.ndarray) -> float:
    """Mean CIEDE2000 difference between CIELAB ``lab`` ``(n, 3)`` and sRGB ``rgb`` ``(n, 3)`` in [0, 1] (1)-(22)."""
    lab = np.ascontiguousarray(lab, dtype=np.float64)
    rgb = np.ascontiguousarray(rgb, dtype=np.float64)
    return float(_sum_ciede2000(lab, rgb, _MATRIX, _WHITE, _ANGLES) / lab.shape[0])


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB ``(n, 3)`` of sRGB ``rgb`` ``(n, 3)`` in [0, 1]: :func:`skimage.color.rgb2lab`'s numbers.

    The same code as :func:`mean_ciede2000`'s, so an image compared with itself differs by exactly 0.
    """
    return _lab_of(np.ascontiguousarray(rgb, dtype=np.float64), _MATRIX, _WHITE)


@numba.njit(cache=True)
def _linear(v):  # pragma: no cover - compiled
    return ((v + 0.055) / 1.055) ** 2.4 if v > 0.04045 else v / 12.92


@numba.njit(cache=True)
def _lab_f(t):  # pragma: no cover - compiled
    return np.cbrt(t) if t > 0.008856 else 7.787 * t + 16.0 / 116.0


@numba.njit(cache=True)
def _to_lab(rgb, i, matrix, white):  # pragma: no cover - compiled
    """Skimage's rgb2lab of pixel ``i``: sRGB decoding, XYZ over the white point, CIELAB."""
    r, g, b = _linear(rgb[i, 0]), _linear(rgb[i, 1]), _linear(rgb[i, 2])
    fx = _lab_f((matrix[0, 0] * r + matrix[0, 1] * g + matrix[0, 2] * b) / white[0])
    fy = _lab_f((matrix[1, 0] * r + matrix[1, 1] * g + matrix[1, 2] * b) / white[1])
    fz = _lab_f((matrix[2, 0] * r + matrix[2, 1] * g + matrix[2, 2] * b) / white[2])
    return 116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)


# Compiled (or loaded from the cache) at import, from these signatures: the bench imports this module while it opens
# a pair, so no first call inside a row's --timeout compiles.
_ROWS, _VECTOR = numba.float64[:, ::1], numba.float64[::1]


@numba.njit(_ROWS(_ROWS, _ROWS, _VECTOR), cache=True)
def _lab_of(rgb, matrix, white):  # pragma: no cover - compiled
    out = np.empty_like(rgb)
    for i in range(rgb.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _to_lab(rgb, i, matrix, white)
    return out


@numba.njit(numba.float64(_ROWS, _ROWS, _ROWS, _VECTOR, _VECTOR), cache=True)
def _sum_ciede2000(lab, rgb, matrix, white, angles):  # pragma: no cover - compiled
    c30, s30, c6, s6, c63, s63 = angles[0], angles[1], angles[2], angles[3], angles[4], angles[5]
    pi, p25 = np.pi, 25.0 ** 7
    total = 0.0
    for i in range(lab.shape[0]):
        l1, a1, b1 = lab[i, 0], lab[i, 1], lab[i, 2]
        l2, a2, b2 = _to_lab(rgb, i, matrix, white)
        c_bar = 0.5 * (np.sqrt(a1 * a1 + b1 * b1) + np.sqrt(a2 * a2 + b2 * b2))  # (2)-(3)
        c7 = c_bar ** 7
        scale = 1.0 + 0.5 * (1.0 - np.sqrt(c7 / (c7 + p25)))  # (4)-(5)
        x1, x2 = a1 * scale, a2 * scale
        c1, c2 = np.sqrt(x1 * x1 + b1 * b1), np.sqrt(x2 * x2 + b2 * b2)  # (6)
        h1, h2 = np.arctan2(b1, x1), np.arctan2(b2, x2)  # (7), in [0, 2 pi)
        if h1 < 0.0:
            h1 += 2.0 * pi
        if h2 < 0.0:
            h2 += 2.0 * pi
        tmp = (0.5 * (l1 + l2) - 50.0) ** 2
        l_term = (l2 - l1) / (1.0 + 0.015 * tmp / np.sqrt(20.0 + tmp))  # (8), (17)
        c_mean = 0.5 * (c1 + c2)
        c_term = (c2 - c1) / (1.0 + 0.045 * c_mean)  # (9), (18)
        h_diff, h_sum, cc = h2 - h1, h1 + h2, c1 * c2
        dh = h_diff  # (10)
        if h_diff > pi:
            dh -= 2.0 * pi
        if h_diff < -pi:
            dh += 2.0 * pi
        if cc == 0.0:
            dh = 0.0
        dh_term = 2.0 * np.sqrt(cc) * np.sin(dh / 2.0)  # (11)
        h_bar = h_sum  # (14)
        if cc != 0.0 and abs(h_diff) > pi:
            h_bar += 2.0 * pi if h_sum < 2.0 * pi else -2.0 * pi
        if cc == 0.0:
            h_bar *= 2.0
        h_bar *= 0.5
        co, si = np.cos(h_bar), np.sin(h_bar)
        co2, si2 = 2.0 * co * co - 1.0, 2.0 * si * co
        co3, si3 = co * (4.0 * co * co - 3.0), si * (3.0 - 4.0 * si * si)
        co4, si4 = 2.0 * co2 * co2 - 1.0, 2.0 * si2 * co2
        t = (1.0 - 0.17 * (co * c30 + si * s30) + 0.24 * co2 + 0.32 * (co3 * c6 - si3 * s6)
             - 0.20 * (co4 * c63 + si4 * s63))  # (15)
        h_term = dh_term / (1.0 + 0.015 * c_mean * t)  # (19)
        c7 = c_mean ** 7
        rc = 2.0 * np.sqrt(c7 / (c7 + p25))  # (21)
        dtheta = np.deg2rad(30.0) * np.exp(-(((np.rad2deg(h_bar) - 275.0) / 25.0) ** 2))  # (20)
        r_term = -np.sin(2.0 * dtheta) * rc * c_term * h_term  # (22)
        total += np.sqrt(max(l_term ** 2 + c_term ** 2 + h_term ** 2 + r_term, 0.0))  # (22)
    return total
