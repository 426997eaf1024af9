"""The compiled (numba) kernels of the joint solver: imported only when they run.

Each is the compiled twin of a NumPy implementation in :mod:`jdr.methods._glr_kernels`
(the same numbers: ``tests/jdr/methods``); importing this module imports numba (half a
second) and decorates the kernels, which compile on their first call or load from numba's
on-disk cache (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

from ._glr_kernels import _EXP_CUTOFF  # noqa: F401  (read by the compiled code)


def _jit(function):
    return numba.njit(parallel=True, fastmath=True, cache=True)(function)


def _jit_inline(function):
    return numba.njit(fastmath=True, cache=True, inline="always")(function)


@_jit_inline
def _edge_pair_sums(bayer, sx, sy, tx, ty, inv_sv2, n, s_acc, v_acc):  # pragma: no cover - compiled
    h_b, w_b = bayer.shape
    ex, ey = tx - sx, ty - sy
    length = np.sqrt(ex * ex + ey * ey)
    cos_h = abs(ex) / length if length > 0 else 0.0
    cos_v = abs(ey) / length if length > 0 else 0.0
    half = (n - 1) / 2.0
    x0 = int(min(max(np.rint((sx + tx) / 2 - half), 0.0), w_b - n))
    y0 = int(min(max(np.rint((sy + ty) / 2 - half), 0.0), h_b - n))
    for q in range(4):
        qy, qx = q // 2, q % 2
        fx = x0 + (qx - x0) % 2
        fy = y0 + (qy - y0) % 2
        s_sum = 0.0
        v_sum = 0.0
        for k in range(2):
            kx = 2 if k == 0 else 0
            ky = 2 - kx
            cos = cos_h if k == 0 else cos_v
            for a in range(0, n - ky, 2):
                for b in range(0, n - kx, 2):
                    px, py = fx + b, fy + a
                    px2, py2 = px + kx, py + ky
                    if (sx - px) ** 2 + (sy - py) ** 2 <= (sx - px2) ** 2 + (sy - py2) ** 2:
                        mx_, my_, nx_, ny_ = px, py, px2, py2
                    else:
                        mx_, my_, nx_, ny_ = px2, py2, px, py
                    dsm = (sx - mx_) ** 2 + (sy - my_) ** 2
                    dtn = (tx - nx_) ** 2 + (ty - ny_) ** 2
                    v = np.exp(-dsm * dtn * inv_sv2) * cos
                    s_sum += v * (bayer[my_, mx_] - bayer[ny_, nx_])
                    v_sum += v
        s_acc[q] = s_sum
        v_acc[q] = v_sum


@_jit
def _pair_sums_numba(bayer, map_x, map_y, sigma_v, n, offsets, sums, weights):  # pragma: no cover - compiled
    h, w = map_x.shape
    inv_sv2 = 1.0 / (sigma_v * sigma_v)
    for y in numba.prange(h):
        s_acc = np.empty(4)
        v_acc = np.empty(4)
        for d in range(4):
            yt = y + offsets[d, 0]
            if yt >= h:
                continue
            for x in range(w):
                xt = x + offsets[d, 1]
                if xt < 0 or xt >= w:
                    continue
                _edge_pair_sums(bayer, np.float64(map_x[y, x]), np.float64(map_y[y, x]), np.float64(map_x[yt, xt]),
                                np.float64(map_y[yt, xt]), inv_sv2, n, s_acc, v_acc)
                for q in range(4):
                    sums[q, d, y, x] = s_acc[q]
                    weights[q, d, y, x] = v_acc[q]
    return sums, weights


@_jit
def _gradients_sq_numba(bayer, map_x, map_y, rho, sigma_v, n, shared, offsets, out):  # pragma: no cover
    h, w = map_x.shape
    rho_a, rho_b, channels = rho.shape[0], rho.shape[1], rho.shape[2]
    inv_sv2 = 1.0 / (sigma_v * sigma_v)
    for y in numba.prange(h):
        s_acc = np.empty(4)
        v_acc = np.empty(4)
        for d in range(4):
            yt = y + offsets[d, 0]
            if yt >= h:
                continue
            for x in range(w):
                xt = x + offsets[d, 1]
                if xt < 0 or xt >= w:
                    continue
                sx, sy = np.float64(map_x[y, x]), np.float64(map_y[y, x])
                _edge_pair_sums(bayer, sx, sy, np.float64(map_x[yt, xt]), np.float64(map_y[yt, xt]), inv_sv2, n,
                                s_acc, v_acc)
                ia = min(max(int(np.floor(sy / 2)), 0), rho_a - 1)
                ib = min(max(int(np.floor(sx / 2)), 0), rho_b - 1)
                total = 0.0
                for c in range(channels):
                    num = 0.0
                    den = 0.0
                    for q in range(4):
                        num += rho[ia, ib, c, q] * s_acc[q]
                        den += rho[ia, ib, c, q] * v_acc[q]
                    delta = num / den if den > 1e-12 else 0.0
                    if shared:
                        total += delta * delta
                    else:
                        out[d, c, y, x] = delta * delta
                if shared:
                    out[d, 0, y, x] = total / channels
    return out


@numba.njit(fastmath=True, cache=True, inline="always")
def _stencil_at(xb, w0, w1, w2, w3, y, xx, mu):  # pragma: no cover - compiled
    """``((I + mu L) x)[y, xx]`` at any pixel, the image's edges included."""
    h, w = xb.shape
    c = xb[y, xx]
    acc = np.float32(0.0)
    if xx + 1 < w:
        acc += w0[y, xx] * (c - xb[y, xx + 1])
    if xx >= 1:
        acc += w0[y, xx - 1] * (c - xb[y, xx - 1])
    if y + 1 < h:
        acc += w1[y, xx] * (c - xb[y + 1, xx])
        if xx + 1 < w:
            acc += w2[y, xx] * (c - xb[y + 1, xx + 1])
        if xx >= 1:
            acc += w3[y, xx] * (c - xb[y + 1, xx - 1])
    if y >= 1:
        acc += w1[y - 1, xx] * (c - xb[y - 1, xx])
        if xx >= 1:
            acc += w2[y - 1, xx - 1] * (c - xb[y - 1, xx - 1])
        if xx + 1 < w:
            acc += w3[y - 1, xx + 1] * (c - xb[y - 1, xx + 1])
    return c + mu * acc


@numba.njit(fastmath=True, cache=True)
def _stencil_row(xb, w0, w1, w2, w3, y, mu, out_row):  # pragma: no cover - compiled
    """``out_row = ((I + mu L) x)[y, :]`` for one image ``xb`` and its weight planes.

    Inner rows run a loop without bounds tests (which the compiler vectorises); the
    first and last row and column take :func:`_stencil_at`.
    """
    h, w = xb.shape
    if y == 0 or y == h - 1 or w < 3:
        for xx in range(w):
            out_row[xx] = _stencil_at(xb, w0, w1, w2, w3, y, xx, mu)
        return
    out_row[0] = _stencil_at(xb, w0, w1, w2, w3, y, 0, mu)
    above, here, below = xb[y - 1], xb[y], xb[y + 1]
    w0y, w1y, w2y, w3y, w1u, w2u, w3u = w0[y], w1[y], w2[y], w3[y], w1[y - 1], w2[y - 1], w3[y - 1]
    for xx in range(1, w - 1):
        c = here[xx]
        acc = (w0y[xx] * (c - here[xx + 1]) + w0y[xx - 1] * (c - here[xx - 1])
               + w1y[xx] * (c - below[xx]) + w2y[xx] * (c - below[xx + 1]) + w3y[xx] * (c - below[xx - 1])
               + w1u[xx] * (c - above[xx]) + w2u[xx - 1] * (c - above[xx - 1]) + w3u[xx + 1] * (c - above[xx + 1]))
        out_row[xx] = c + mu * acc
    out_row[w - 1] = _stencil_at(xb, w0, w1, w2, w3, y, w - 1, mu)


@numba.njit(parallel=True, fastmath=True, cache=True)
def _system_apply_numba(x, weights, mu, out):  # pragma: no cover - compiled
    batch, h, _ = x.shape
    bw = weights.shape[1]
    for row in numba.prange(batch * h):
        b, y = row // h, row % h
        pb = b % bw
        _stencil_row(x[b], weights[0, pb], weights[1, pb], weights[2, pb], weights[3, pb], y, mu, out[b, y])
    return out


@_jit
def _cg_numba(b, x, weights, inv_diag, mu, tol, maxiter, r, p, ap, part_a, part_b, part_c):  # pragma: no cover
    batch, h, w = b.shape
    bw = weights.shape[1]
    rows = batch * h
    # z = inv_diag * r is recomputed where needed rather than stored. Per-row partial sums
    # keep the reductions deterministic whatever the thread count.
    _system_apply_numba(x, weights, mu, ap)
    for row in numba.prange(rows):
        bi, y = row // h, row % h
        inv = inv_diag[bi % bw, y]
        rz_row = 0.0
        rr_row = 0.0
        bb_row = 0.0
        for xx in range(w):
            ri = b[bi, y, xx] - ap[bi, y, xx]
            zi = ri * inv[xx]
            r[bi, y, xx] = ri
            p[bi, y, xx] = zi
            rz_row += ri * zi
            rr_row += ri * ri
            bb_row += b[bi, y, xx] * b[bi, y, xx]
        part_a[row], part_b[row], part_c[row] = rz_row, rr_row, bb_row
    rz, rr, bb = part_a.sum(), part_b.sum(), part_c.sum()
    b_norm = np.sqrt(bb) if bb > 0 else 1.0
    res = np.sqrt(rr) / b_norm
    it = 0
    while res > tol and it < maxiter:
        for row in numba.prange(rows):
            bi, y = row // h, row % h
            pb = bi % bw
            _stencil_row(p[bi], weights[0, pb], weights[1, pb], weights[2, pb], weights[3, pb], y, mu, ap[bi, y])
            acc = 0.0
            for xx in range(w):
                acc += p[bi, y, xx] * ap[bi, y, xx]
            part_a[row] = acc
        alpha = np.float32(rz / part_a.sum())
        for row in numba.prange(rows):
            bi, y = row // h, row % h
            inv = inv_diag[bi % bw, y]
            rr_row = 0.0
            rz_row = 0.0
            for xx in range(w):
                x[bi, y, xx] += alpha * p[bi, y, xx]
                ri = r[bi, y, xx] - alpha * ap[bi, y, xx]
                r[bi, y, xx] = ri
                zi = ri * inv[xx]
                rr_row += ri * ri
                rz_row += ri * zi
            part_b[row], part_c[row] = rr_row, rz_row
        it += 1
        res = np.sqrt(part_b.sum()) / b_norm
        if res <= tol:
            break
        rz_new = part_c.sum()
        beta = np.float32(rz_new / rz)
        rz = rz_new
        for row in numba.prange(rows):
            bi, y = row // h, row % h
            inv = inv_diag[bi % bw, y]
            for xx in range(w):
                p[bi, y, xx] = r[bi, y, xx] * inv[xx] + beta * p[bi, y, xx]
    return x, it, res


@_jit
def _image_exponents_numba(x, sigma_w, groups, offsets, out):  # pragma: no cover - compiled
    """``out = -(x_i - x_j)^2 / sigma_w^2`` of (3.5) per edge, ``-inf`` for an edge off the image or past the cutoff.

    Row by row: the squared differences summed over the groups, then scaled, so that each loop vectorises; the
    exponential itself is NumPy's, in :func:`jdr.methods._glr_kernels.image_weights`.
    """
    batch, h, w = x.shape
    planes = batch // groups
    scale = np.float32(1.0 / (sigma_w * sigma_w * groups))
    never = np.float32(-np.inf)
    for row in numba.prange(planes * h):
        pb, y = row // h, row % h
        for d in range(4):
            dy, dx = offsets[d, 0], offsets[d, 1]
            o = out[d, pb, y]
            if y + dy >= h:
                o[:] = never
                continue
            lo, hi = max(0, -dx), min(w, w - dx)
            o[:] = np.float32(0.0)
            for g in range(groups):
                here, there = x[g * planes + pb, y], x[g * planes + pb, y + dy]
                for xx in range(lo, hi):
                    diff = here[xx] - there[xx + dx]
                    o[xx] += diff * diff
            for xx in range(w):
                arg = o[xx] * scale
                o[xx] = -arg if arg < _EXP_CUTOFF else never
            o[:lo] = never
            o[hi:] = never
    return out
