"""Reference implementation of the joint solver: Algorithm 1 of the thesis, literally.

F. Lan, MSc thesis, York University 2020, section 3 and Algorithm 1. One patch at a
time, one colour at a time, one pixel pair and one Bayer pair at a time, with an
explicit sparse Laplacian and SciPy's conjugate gradient. It is slow (seconds for
64 x 64) and exists as the oracle for :mod:`jdr.methods.lan2020`, which must agree
with it (``tests/jdr/methods/test_lan2020.py``). It is not registered as a method.

It follows the same documented choices as the fast solver (see that module's
docstring): the same-colour bilinear ``H_c``, the n x n block nearest the
midpoint of s and t, pairs 2 px apart within a sub-image, m nearer s, rho from the
correlation of the sub-images over the patch's Bayer bounding box (MATLAB's
``corr2``, here :func:`numpy.corrcoef`), patches averaged where they overlap.
``rho="local"`` reuses :func:`jdr.methods.lan2020.local_correlations` (a window
statistic, not part of Algorithm 1).

References
----------
- ``lan2020thesis``: F. Lan, "Joint demosaicking / rectification of fisheye camera images using
  multi-color graph Laplacian regularization", MSc thesis, York University, 2020, Algorithm 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from ..cfa import pattern_tile
from .lan2020 import OPPONENT, JointConfig, _data_term, _patch_origins, _pilot, local_correlations, rho_table

__all__ = ["reference_rectify"]

NEIGHBOURS_8 = ((0, 1), (1, 0), (1, 1), (1, -1))


def _same_colour_bilinear(bayer, x, y, channel, tile):
    """H_c y at one point: bilinear interpolation of the channel's own samples."""
    h_b, w_b = bayer.shape
    x = min(max(x, 0.0), w_b - 1.0)
    y = min(max(y, 0.0), h_b - 1.0)
    if channel in (0, 2):
        (qy,), (qx,) = np.nonzero(tile == channel)
        n_u, n_v = (w_b - qx + 1) // 2, (h_b - qy + 1) // 2
        u = min(max((x - qx) / 2.0, 0.0), n_u - 1.0)
        v = min(max((y - qy) / 2.0, 0.0), n_v - 1.0)
        u0, v0 = min(math.floor(u), n_u - 2), min(math.floor(v), n_v - 2)
        fu, fv = u - u0, v - v0

        def sample(uu, vv):
            return float(bayer[qy + 2 * vv, qx + 2 * uu])

        return ((1 - fv) * ((1 - fu) * sample(u0, v0) + fu * sample(u0 + 1, v0))
                + fv * ((1 - fu) * sample(u0, v0 + 1) + fu * sample(u0 + 1, v0 + 1)))
    parity = int(np.nonzero(tile.ravel() == 1)[0][0] % 2)
    u, v = (x + y - parity) / 2.0, (y - x - parity) / 2.0
    u0, v0 = math.floor(u), math.floor(v)
    fu, fv = u - u0, v - v0
    total = 0.0
    for du, dv, weight in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv),
                           (1, 1, fu * fv)):
        gx = int(min(max(u0 + du - (v0 + dv), 0), w_b - 1))
        gy = int(min(max(u0 + du + v0 + dv + parity, 0), h_b - 1))
        if (gx + gy) % 2 != parity:
            gx = gx - 1 if gx > 0 else gx + 1
        total += weight * float(bayer[gy, gx])
    return total


def _pairs_in_block(x0, y0, n):
    """Pairs (p1, p2, sub-image q) of same-colour pixels 2 px apart inside the n x n block (Fig. 3.2a)."""
    pairs = []
    for py in range(y0, y0 + n):
        for px in range(x0, x0 + n):
            q = 2 * (py % 2) + (px % 2)
            if px + 2 < x0 + n:
                pairs.append(((px, py), (px + 2, py), q))
            if py + 2 < y0 + n:
                pairs.append(((px, py), (px, py + 2), q))
    return pairs


def _ml_gradient(bayer, s, t, rho_c, cfg):
    """(3.9): the weighted mean of the pair gradients (3.10) with the weights (3.11)."""
    h_b, w_b = bayer.shape
    n = cfg.neighbourhood
    x0 = int(min(max(round((s[0] + t[0]) / 2 - (n - 1) / 2), 0), w_b - n))
    y0 = int(min(max(round((s[1] + t[1]) / 2 - (n - 1) / 2), 0), h_b - n))
    st = (t[0] - s[0], t[1] - s[1])
    st_len = math.hypot(*st)
    numerator = denominator = 0.0
    for p1, p2, q in _pairs_in_block(x0, y0, n):
        # m is the pixel of the pair nearer s (Fig. 3.2c-d)
        if (s[0] - p1[0]) ** 2 + (s[1] - p1[1]) ** 2 <= (s[0] - p2[0]) ** 2 + (s[1] - p2[1]) ** 2:
            m, nn = p1, p2
        else:
            m, nn = p2, p1
        delta = float(bayer[m[1], m[0]]) - float(bayer[nn[1], nn[0]])                   # (3.10)
        mn = (p2[0] - p1[0], p2[1] - p1[1])
        cos_theta = abs(st[0] * mn[0] + st[1] * mn[1]) / (st_len * math.hypot(*mn)) if st_len > 0 else 0.0
        d_sm = (s[0] - m[0]) ** 2 + (s[1] - m[1]) ** 2
        d_tn = (t[0] - nn[0]) ** 2 + (t[1] - nn[1]) ** 2
        v = math.exp(-d_sm * d_tn / cfg.sigma_v**2) * cos_theta * rho_c[q]                # (3.11)
        numerator += v * delta
        denominator += v
    return numerator / denominator if denominator > 1e-12 else 0.0


def _corr2(a, b):
    a, b = a.ravel(), b.ravel()
    if a.std() * b.std() <= 1e-12:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _patch_rho(bayer, map_x, map_y, oy, ox, size, cfg, pattern):
    """Rho over the Bayer bounding box of the patch, from the four sub-images (Fig. 3.3)."""
    h, w = bayer.shape
    px = map_x[oy:oy + size, ox:ox + size]
    py = map_y[oy:oy + size, ox:ox + size]
    reach = cfg.neighbourhood
    a0 = int(np.clip(np.floor((py.min() - reach) / 2), 0, h // 2))
    a1 = int(np.clip(np.ceil((py.max() + reach) / 2) + 1, 0, h // 2))
    b0 = int(np.clip(np.floor((px.min() - reach) / 2), 0, w // 2))
    b1 = int(np.clip(np.ceil((px.max() + reach) / 2) + 1, 0, w // 2))
    a1, b1 = max(a1, a0 + 1), max(b1, b0 + 1)
    subs = [bayer[qy::2, qx::2][a0:a1, b0:b1] for qy in (0, 1) for qx in (0, 1)]
    corr = np.array([[_corr2(subs[q], subs[r]) if q != r else 1.0 for r in range(4)] for q in range(4)])
    return rho_table(corr, pattern)                                                     # (3, 4)


def _laplacian(size_y, size_x, weight_of_edge):
    """L = D - W (section 2.2) of the 8-connected patch graph, as a sparse matrix."""
    n = size_y * size_x
    rows, cols, vals = [], [], []
    for y in range(size_y):
        for x in range(size_x):
            for dy, dx in NEIGHBOURS_8:
                yy, xx = y + dy, x + dx
                if 0 <= yy < size_y and 0 <= xx < size_x:
                    wij = weight_of_edge(y, x, yy, xx)
                    i, j = y * size_x + x, yy * size_x + xx
                    rows += [i, j]
                    cols += [j, i]
                    vals += [wij, wij]
    adjacency = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))
    degree = scipy.sparse.diags(np.asarray(adjacency.sum(axis=1)).ravel())
    return (degree - adjacency).tocsr()


def _solve(laplacian, rhs, x0, mu):
    """(3.2) by conjugate gradient."""
    system = scipy.sparse.identity(laplacian.shape[0], format="csr") + mu * laplacian
    x, info = scipy.sparse.linalg.cg(system, rhs, x0=x0, rtol=1e-10, atol=0.0, maxiter=5000)
    if info != 0:
        raise RuntimeError(f"reference CG did not converge (info {info})")
    return x


def _solve_coupled(laplacian, rhs, x0, mu, chroma_mu):
    """The three colours at once.

    ``(I + mu (T^T diag(1, c, c) T) kron L) x = b`` with T the opponent basis, the luminance / chroma prior of
    ``chroma_mu`` written in RGB, without a change of basis.
    """
    coupling = OPPONENT.T @ np.diag([1.0, chroma_mu, chroma_mu]) @ OPPONENT                  # 3 x 3, in RGB
    n = laplacian.shape[0]
    system = scipy.sparse.identity(3 * n, format="csr") + mu * scipy.sparse.kron(coupling, laplacian, format="csr")
    x, info = scipy.sparse.linalg.cg(system, np.concatenate(rhs), x0=np.concatenate(x0), rtol=1e-10, atol=0.0,
                                     maxiter=5000)
    if info != 0:
        raise RuntimeError(f"reference CG did not converge (info {info})")
    return list(x.reshape(3, n))


@dataclass(frozen=True)
class _Inputs:
    """The mosaic and map in float64, and what the library computes for the reference.

    The rho window table, the pilot and a demosaicked data term: the parts that are not Algorithm 1.
    """

    bayer: np.ndarray
    map_x: np.ndarray
    map_y: np.ndarray
    tile: np.ndarray
    cfg: JointConfig
    local: np.ndarray | None
    pilot: np.ndarray | None
    demosaicked: np.ndarray | None


def reference_rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, pattern: str = "RGGB",
                      config: JointConfig | None = None, sigma: float | None = None) -> np.ndarray:
    """Algorithm 1, patch by patch and channel by channel; returns ``h x w x 3`` in [0, 1].

    Supports every ``data_term`` (others than ``bayer_bilinear`` come from the
    library's demosaickers), ``rho`` in {"patch", "local", "none"},
    ``graph`` in {"per_channel", "shared"}, ``fidelity`` in {"previous", "data"} and
    ``patch_size=None`` (one patch); a pilot ``guide`` (the library's pilot at the
    given ``sigma``, whose channel-mean squared differences give the first weights)
    and ``chroma_mu`` (one coupled solve of the three colours).
    """
    cfg = (config or JointConfig()).validate()
    inputs = _inputs(bayer, map_x, map_y, pattern, cfg, sigma)
    h, w = inputs.map_x.shape
    size_y, size_x = (h, w) if cfg.patch_size is None else (min(cfg.patch_size, h), min(cfg.patch_size, w))
    origins_y = [0] if cfg.patch_size is None else _patch_origins(h, size_y, cfg.stride)
    origins_x = [0] if cfg.patch_size is None else _patch_origins(w, size_x, cfg.stride)
    total = np.zeros((h, w, 3))
    count = np.zeros((h, w))
    for oy in origins_y:
        for ox in origins_x:
            total[oy:oy + size_y, ox:ox + size_x] += _reference_patch(inputs, pattern, oy, ox, size_y, size_x)
            count[oy:oy + size_y, ox:ox + size_x] += 1
    return np.clip(total / count[..., None], 0.0, 1.0)


def _inputs(bayer, map_x, map_y, pattern, cfg, sigma) -> _Inputs:
    bayer32, x32, y32 = (np.asarray(a, dtype=np.float32) for a in (bayer, map_x, map_y))
    local = rho_table(local_correlations(bayer32, cfg.rho_window), pattern) if cfg.rho == "local" else None
    pilot = None
    if cfg.guide != "bayer":  # the pilot method is the library's, as a demosaicker is
        pilot = np.moveaxis(_pilot(cfg.guide, bayer32, x32, y32, pattern, sigma, search_window=cfg.pilot_search),
                            -1, 0).astype(np.float64)
    demosaicked = None
    if cfg.data_term != "bayer_bilinear":
        demosaicked = _data_term(bayer32, x32, y32, pattern, cfg.data_term)
    return _Inputs(np.asarray(bayer, dtype=np.float64), np.asarray(map_x, dtype=np.float64),
                   np.asarray(map_y, dtype=np.float64), pattern_tile(pattern), cfg, local, pilot, demosaicked)


def _reference_patch(inputs: _Inputs, pattern, oy, ox, size_y, size_x) -> np.ndarray:
    """One patch: its pair gradients (lines 1-7), observations ``H_c y`` and the solves (lines 8-12)."""
    rho_at = _rho_at(inputs, pattern, oy, ox, size_y)
    gradients = _pair_gradients(inputs, rho_at, oy, ox, size_y, size_x) if inputs.cfg.guide == "bayer" else {}
    if inputs.cfg.data_term == "bayer_bilinear":
        rhs = np.array([[_same_colour_bilinear(inputs.bayer, inputs.map_x[y, x], inputs.map_y[y, x], c, inputs.tile)
                         for y in range(oy, oy + size_y) for x in range(ox, ox + size_x)] for c in range(3)])
    else:  # a library demosaicker + remap: not part of Algorithm 1, so not re-implemented here
        rhs = inputs.demosaicked[:, oy:oy + size_y, ox:ox + size_x].reshape(3, -1).astype(np.float64)
    first = [_first_weight(inputs, gradients, oy, ox, c) for c in range(3)]
    estimates = _iterate(inputs.cfg, rhs, first, size_y, size_x)
    return np.stack([e.reshape(size_y, size_x) for e in estimates], axis=-1)


def _rho_at(inputs: _Inputs, pattern, oy, ox, size_y):
    """``rho_at(y, x, channel)``: the rho of (3.11) at a rectified pixel."""
    cfg = inputs.cfg
    if cfg.rho == "patch":
        rho_patch = _patch_rho(inputs.bayer, inputs.map_x, inputs.map_y, oy, ox, size_y, cfg, pattern)
        return lambda y, x, channel: rho_patch[channel]
    if cfg.rho == "local":
        local = inputs.local

        def local_rho(y, x, channel):
            a = min(max(int(math.floor(inputs.map_y[y, x] / 2)), 0), local.shape[0] - 1)
            b = min(max(int(math.floor(inputs.map_x[y, x] / 2)), 0), local.shape[1] - 1)
            return local[a, b, channel]
        return local_rho
    return lambda y, x, channel: np.ones(4)


def _pair_gradients(inputs: _Inputs, rho_at, oy, ox, size_y, size_x) -> dict:
    """Algorithm 1, lines 1-7: the Bayer-estimated gradient of every pixel pair of the patch, per channel."""
    gradients = {}
    map_x, map_y = inputs.map_x, inputs.map_y
    for y in range(oy, oy + size_y):
        for x in range(ox, ox + size_x):
            for dy, dx in NEIGHBOURS_8:
                yy, xx = y + dy, x + dx
                if oy <= yy < oy + size_y and ox <= xx < ox + size_x:
                    s, t = (map_x[y, x], map_y[y, x]), (map_x[yy, xx], map_y[yy, xx])
                    gradients[(y, x, yy, xx)] = [_ml_gradient(inputs.bayer, s, t, rho_at(y, x, c), inputs.cfg)
                                                 for c in range(3)]
    return gradients


def _first_weight(inputs: _Inputs, gradients: dict, oy, ox, channel):
    """The first solve's edge weight (3.5) of ``channel``, from the pair gradients or the pilot."""
    cfg = inputs.cfg

    def weight(y, x, yy, xx):
        if cfg.guide != "bayer":
            d2 = np.mean(np.square(inputs.pilot[:, y + oy, x + ox] - inputs.pilot[:, yy + oy, xx + ox]))
            return math.exp(-d2 / cfg.sigma_w**2)
        g = gradients[(y + oy, x + ox, yy + oy, xx + ox)]
        d2 = np.mean(np.square(g)) if cfg.graph == "shared" else g[channel] ** 2
        return math.exp(-d2 / cfg.sigma_w**2)                                            # (3.5)
    return weight


def _refined_weight(previous, cfg, channel=None):
    """The re-weighted edge weight (3.5) from the current estimate (line 11).

    Of ``channel``, or of the three colours' mean squared difference (``channel`` None: one shared graph).
    """
    def weight(y, x, yy, xx):
        if channel is None:
            d2 = np.mean([(p[y, x] - p[yy, xx]) ** 2 for p in previous])
        else:
            d2 = (previous[channel][y, x] - previous[channel][yy, xx]) ** 2
        return math.exp(-d2 / cfg.sigma_w_refine**2)
    return weight


def _iterate(cfg, rhs, first, size_y, size_x) -> list[np.ndarray]:
    """Algorithm 1, lines 8-12: solve (3.2), re-weight, solve again, ``cfg.iterations`` times."""
    estimates = [None, None, None]
    for iteration in range(cfg.iterations):
        previous = [e.reshape(size_y, size_x) if e is not None else None for e in estimates]
        if cfg.chroma_mu != 1.0:  # graph "shared": one Laplacian, the colours coupled through it
            if iteration == 0:
                estimates = _solve_coupled(_laplacian(size_y, size_x, first[0]), rhs, rhs, cfg.mu, cfg.chroma_mu)
                continue
            target = rhs if cfg.fidelity == "data" else [p.ravel() for p in previous]
            estimates = _solve_coupled(_laplacian(size_y, size_x, _refined_weight(previous, cfg)), target, estimates,
                                       cfg.mu, cfg.chroma_mu)
            continue
        for c in range(3):
            if iteration == 0:
                weight = first[c]
            else:  # signal-dependent re-weighting from the current estimate (line 11)
                weight = _refined_weight(previous, cfg, None if cfg.graph == "shared" else c)
            start = rhs[c] if estimates[c] is None else estimates[c]
            # fidelity "previous": the last estimate is the next observation (iterated GLR)
            target = rhs[c] if iteration == 0 or cfg.fidelity == "data" else previous[c].ravel()
            estimates[c] = _solve(_laplacian(size_y, size_x, weight), target, start, cfg.mu)
    return estimates
