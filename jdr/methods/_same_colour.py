"""The thesis's data term ``H_c y`` (3.1).

Each colour's Bayer samples interpolated bilinearly at the mapped points (shared by :mod:`.lan2020` and
:mod:`.venkatakrishnan2013`).

References
----------
- ``lan2020thesis``: F. Lan, "Joint demosaicking / rectification of fisheye camera images
  using multi-color graph Laplacian regularization", MSc thesis, York University, 2020, (3.1).
"""

from __future__ import annotations

import numpy as np

from ..cfa import pattern_tile

__all__ = ["interpolate_same_colour"]


def interpolate_same_colour(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray,
                            pattern: str = "RGGB", *, rows_per_chunk: int = 128, power: int = 1) -> np.ndarray:
    """``H_c y`` for c = R, G, B: bilinear interpolation of one colour's samples (3.1).

    With ``power=2`` each weight is squared: given the samples' noise variances
    instead of the mosaic, that is the exact variance of ``H_c y`` (the samples'
    noise is independent and ``H_c`` is linear).

    R and B lie on lattices of spacing 2 and are interpolated on their quarter-size
    sub-image; G lies on a quincunx lattice and is interpolated bilinearly in the
    45-degree rotated coordinates ``u = (x + y - p) / 2``, ``v = (y - x - p) / 2``,
    in which the G sites (``x + y = p`` mod 2) form a unit square lattice.
    Locations beyond the sensor are clamped to its border. Exact (float64)
    weights, unlike ``cv2.remap``'s 1/32-px fixed-point ones.

    Returns
    -------
    ndarray
        float32 ``(3, h, w)`` on the map's grid.
    """
    tile = pattern_tile(pattern)
    bayer = np.asarray(bayer, dtype=np.float32)
    out = np.empty((3,) + np.shape(map_x), np.float32)
    for r0 in range(0, out.shape[1], rows_per_chunk):  # bounds the float64 temporaries
        rows = slice(r0, r0 + rows_per_chunk)
        out[:, rows] = _interpolate_rows(bayer, np.asarray(map_x[rows], np.float64),
                                         np.asarray(map_y[rows], np.float64), tile, power)
    return out


def _interpolate_rows(bayer, x, y, tile, power=1):
    h_b, w_b = bayer.shape
    x = np.clip(x, 0, w_b - 1)
    y = np.clip(y, 0, h_b - 1)
    out = np.empty((3,) + x.shape, np.float32)
    for channel in (0, 2):
        (qy,), (qx,) = np.nonzero(tile == channel)
        sub = bayer[qy::2, qx::2]
        u = np.clip((x - qx) / 2.0, 0, sub.shape[1] - 1)
        v = np.clip((y - qy) / 2.0, 0, sub.shape[0] - 1)
        u0 = np.minimum(np.floor(u), sub.shape[1] - 2).astype(np.int64)
        v0 = np.minimum(np.floor(v), sub.shape[0] - 2).astype(np.int64)
        fu, fv = u - u0, v - v0
        wu0, wu1, wv0, wv1 = 1 - fu, fu, 1 - fv, fv
        if power != 1:
            wu0, wu1, wv0, wv1 = wu0 ** power, wu1 ** power, wv0 ** power, wv1 ** power
        out[channel] = (wv0 * (wu0 * sub[v0, u0] + wu1 * sub[v0, u0 + 1])
                        + wv1 * (wu0 * sub[v0 + 1, u0] + wu1 * sub[v0 + 1, u0 + 1]))
    parity = int(np.nonzero(tile.ravel() == 1)[0][0] % 2)  # e.g. RGGB: G at (0, 1), x + y odd
    u, v = (x + y - parity) / 2.0, (y - x - parity) / 2.0
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = u - u0, v - v0
    acc = np.zeros(x.shape)
    for du, dv, weight in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv),
                           (1, 1, fu * fv)):
        uu, vv = u0 + du, v0 + dv
        gx = np.clip(uu - vv, 0, w_b - 1).astype(np.int64)
        gy = np.clip(uu + vv + parity, 0, h_b - 1).astype(np.int64)
        # A site clipped at the sensor border may land on a non-green pixel: step to its green neighbour.
        wrong = (gx + gy) % 2 != parity
        gx = np.where(wrong, np.where(gx > 0, gx - 1, gx + 1), gx)
        acc += (weight if power == 1 else weight ** power) * bayer[gy, gx]
    out[1] = acc
    return out
