"""Hot loops of the joint solver.

Gradient observations (3.10)-(3.11), the graph Laplacian of (3.5) and the conjugate-gradient solve of (3.2).

Each kernel has a NumPy implementation, vectorised over all edges or pixels and
looping only over the fixed 16 pair slots or 4 edge directions, and, when numba is
installed, a compiled one; both compute the same numbers (``tests/jdr/methods``
checks this). Graph signals are batched ``(B, h, w)``; edge weights are
``(4, Bw, h, w)`` with ``Bw`` dividing ``B``: signal ``b`` uses weight plane
``b % Bw``, so one graph can serve all three colour channels.
"""

from __future__ import annotations

import importlib.util

import numpy as np

__all__ = ["EDGE_OFFSETS", "HAVE_NUMBA", "edge_slices", "edge_weight", "pair_sums", "bayer_gradients_sq", "laplacian_apply", "laplacian_degree",
           "conjugate_gradient", "image_weights", "use_numba", "kernels_cached", "announce_compile"]

# (dy, dx) of the 4 edges stored at each pixel of the 8-connected graph:
# right, down, down-right, down-left. Edge d of pixel (y, x) joins it to (y + dy, x + dx).
EDGE_OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1))
_OFFSETS = np.array(EDGE_OFFSETS, dtype=np.int64)
#: Whether numba is installed (found, not imported: the compiled kernels load when they first run).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None
# Weights below exp(-40) (4e-18) are set to 0: products of smaller ones with pixel differences
# are subnormal floats, which slow every multiplication they enter by an order of magnitude.
_EXP_CUTOFF = np.float32(40.0)


def edge_weight(delta_sq: np.ndarray, sigma_w: float) -> np.ndarray:
    """``exp(-Delta^2 / sigma_w^2)`` of (3.5) in float32, flushed to 0 below ``exp(-40)``."""
    arg = np.asarray(delta_sq, dtype=np.float32) / np.float32(sigma_w**2)
    return np.where(arg < _EXP_CUTOFF, np.exp(-np.minimum(arg, _EXP_CUTOFF)), np.float32(0.0)).astype(np.float32)


def zeros(shape, dtype=np.float32) -> np.ndarray:
    """``np.zeros`` through ``np.empty``.

    NumPy asks the kernel for huge pages for large empty arrays but not for calloc'ed ones, and first-touch faults
    on 4 KiB pages cost more than the arithmetic here (about 7 us a page measured on these machines). Kernel
    outputs are allocated this way and passed in, for the same reason.
    """
    out = np.empty(shape, dtype)
    out.fill(0)
    return out


def _numba():
    """:mod:`jdr.methods._glr_numba`, the compiled kernels (imports numba on first use)."""
    from . import _glr_numba

    return _glr_numba


def _dispatchers():
    """The compiled kernels that numba compiles on their own (not those inlined into others)."""
    import numba

    return [v for v in vars(_numba()).values() if isinstance(v, numba.core.registry.CPUDispatcher)
            and v.targetoptions.get("inline", "never") != "always"]


def kernels_cached() -> bool:
    """Whether the kernels have compiled in this environment before (numba's on-disk cache holds them).

    A first call then loads them rather than compiling for 20-40 s. Any kernel's cache entry
    counts: the default solver compiles only the kernels it calls, so requiring every kernel
    (as jdr did at first) said "compiling" on every call with a warm cache. True without numba,
    and where this numba keeps its cache elsewhere (nothing to say then).
    """
    if not HAVE_NUMBA:
        return True
    import os

    for kernel in _dispatchers():
        try:
            index = kernel._cache._cache_file._index_path
        except AttributeError:  # another numba's internals
            return True
        if os.path.exists(index):
            return True
    return False


_ANNOUNCED = []


def announce_compile() -> None:
    """Say once a process, in one line on stderr, that the kernels compile now (numba's cache is cold)."""
    if _ANNOUNCED:
        return
    _ANNOUNCED.append(True)
    if not kernels_cached():
        import sys

        print("jdr: compiling the joint solver's kernels (numba), once for this environment: about 20-40 s",
              file=sys.stderr, flush=True)


def use_numba(backend: str) -> bool:
    """Resolve ``backend`` ("auto", "numba", "numpy") to whether the compiled kernels run."""
    if backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend 'numba' asked for, but numba is not installed")
    return HAVE_NUMBA if backend == "auto" else backend == "numba"


def edge_slices(h: int, w: int, dy: int, dx: int):
    """Slices of the pixels that have a neighbour in direction (dy, dx), and of those neighbours."""
    src = (slice(0, h - dy), slice(max(0, -dx), w - max(0, dx)))
    dst = (slice(dy, h), slice(max(0, dx), w + min(0, dx)))
    return src, dst


# --------------------------------------------------------------------------------------------
# Gradient observations (3.10)-(3.11), grouped by the sub-image of the pair.
# --------------------------------------------------------------------------------------------

def _pair_sums_numpy(bayer, map_x, map_y, sigma_v, n, rows_per_chunk=64):
    h_b, w_b = bayer.shape
    h, w = map_x.shape
    sums = zeros((4, 4, h, w))     # S_q: sum of v * delta, per sub-image q and direction d
    weights = zeros((4, 4, h, w))  # V_q: sum of v
    inv_sv2 = 1.0 / sigma_v**2
    for d, (dy, dx) in enumerate(EDGE_OFFSETS):
        src, dst = edge_slices(h, w, dy, dx)
        sx_all, sy_all = map_x[src].astype(np.float64), map_y[src].astype(np.float64)
        tx_all, ty_all = map_x[dst].astype(np.float64), map_y[dst].astype(np.float64)
        for r0 in range(0, sx_all.shape[0], rows_per_chunk):
            rs = slice(r0, r0 + rows_per_chunk)
            sx, sy, tx, ty = sx_all[rs], sy_all[rs], tx_all[rs], ty_all[rs]
            ex, ey = tx - sx, ty - sy
            length = np.hypot(ex, ey)
            safe = np.where(length > 0, length, np.inf)
            cos_h, cos_v = np.abs(ex) / safe, np.abs(ey) / safe
            x0 = np.clip(np.rint((sx + tx) / 2 - (n - 1) / 2), 0, w_b - n).astype(np.int64)
            y0 = np.clip(np.rint((sy + ty) / 2 - (n - 1) / 2), 0, h_b - n).astype(np.int64)
            s_acc = np.zeros((4,) + sx.shape)
            v_acc = np.zeros((4,) + sx.shape)
            for q in range(4):
                qy, qx = divmod(q, 2)
                fx = x0 + (qx - x0) % 2  # first column of parity qx in the block
                fy = y0 + (qy - y0) % 2
                for kx, ky, cos in ((2, 0, cos_h), (0, 2, cos_v)):
                    for a in range(0, n - ky, 2):
                        for b in range(0, n - kx, 2):
                            px, py = fx + b, fy + a
                            px2, py2 = px + kx, py + ky
                            first_is_m = (sx - px) ** 2 + (sy - py) ** 2 <= (sx - px2) ** 2 + (sy - py2) ** 2
                            mx_, my_ = np.where(first_is_m, px, px2), np.where(first_is_m, py, py2)
                            nx_, ny_ = np.where(first_is_m, px2, px), np.where(first_is_m, py2, py)
                            dsm = (sx - mx_) ** 2 + (sy - my_) ** 2
                            dtn = (tx - nx_) ** 2 + (ty - ny_) ** 2
                            v = np.exp(-dsm * dtn * inv_sv2) * cos
                            s_acc[q] += v * (bayer[my_, mx_] - bayer[ny_, nx_])
                            v_acc[q] += v
            rows = slice(r0, r0 + sx.shape[0])  # source rows start at 0 for every direction
            sums[:, d, rows, src[1]] = s_acc
            weights[:, d, rows, src[1]] = v_acc
    return sums, weights


def pair_sums(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, sigma_v: float, neighbourhood: int = 4,
              backend: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Per-edge sums of the weighted gradient observations of (3.9), by sub-image.

    For every edge (i, j) of the 8-connected rectified graph, with mapped points
    s = f(i), t = f(j) in the Bayer grid, take the ``n x n`` Bayer block N_ij whose
    centre is nearest the midpoint of s and t (clamped to the sensor), and every
    pair (m, n) of horizontally or vertically adjacent pixels of one of the four
    sub-images (tile positions R, G1, G2, B; adjacent means 2 px apart). ``m`` is
    the pixel of the pair nearer s (thesis Fig. 3.2). Each pair gives

    - the observation ``delta = y_m - y_n`` (3.10), and
    - the weight ``v = exp(-|l_s - l_m|^2 |l_t - l_n|^2 / sigma_v^2) cos(theta)`` (3.11)
      without its rho factor, theta the acute angle between (s, t) and (m, n).

    Returns
    -------
    sums, weights : ndarray
        float32 ``(4, 4, H, W)`` arrays indexed ``[q, d, y, x]``: ``sum v delta`` and
        ``sum v`` over the pairs of tile position ``q = 2 * row + col`` for edge
        direction ``d`` of :data:`EDGE_OFFSETS`. The correlation factor rho of
        (3.11) depends only on q and the target channel, so (3.9) is
        ``Delta_c = sum_q rho_cq S_q / sum_q rho_cq V_q``.
    """
    bayer, map_x, map_y = (np.ascontiguousarray(a, dtype=np.float32) for a in (bayer, map_x, map_y))
    if use_numba(backend):
        h, w = map_x.shape
        return _numba()._pair_sums_numba(bayer, map_x, map_y, float(sigma_v), int(neighbourhood), _OFFSETS,
                                zeros((4, 4, h, w)), zeros((4, 4, h, w)))
    return _pair_sums_numpy(bayer, map_x, map_y, float(sigma_v), int(neighbourhood))


def bayer_gradients_sq(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, rho: np.ndarray, *,
                       sigma_v: float, neighbourhood: int = 4, shared: bool = False, backend: str = "auto",
                       rows_per_chunk: int = 64) -> np.ndarray:
    """Squared ML gradient estimates (3.9) on every edge, with rho looked up by location.

    ``Delta_c = sum_q rho_cq S_q / sum_q rho_cq V_q`` with S, V from :func:`pair_sums`.

    Parameters
    ----------
    rho : ndarray
        ``(A, B, C, 4)`` table of rho (3.11) at sub-image resolution: an edge uses the
        entry at ``(floor(y_s / 2), floor(x_s / 2))`` of its source point s, clamped;
        ``A = B = 1`` for a constant rho.
    shared : bool
        Return the mean of ``Delta_c^2`` over the C channels (one graph for all).

    Returns
    -------
    ndarray
        float32 ``(4, C or 1, h, w)``; 0 where no pair has weight.
    """
    bayer, map_x, map_y = (np.ascontiguousarray(a, dtype=np.float32) for a in (bayer, map_x, map_y))
    rho = np.ascontiguousarray(rho, dtype=np.float64)
    h, w = map_x.shape
    channels = rho.shape[2]
    out = zeros((4, 1 if shared else channels, h, w))
    if use_numba(backend):
        return _numba()._gradients_sq_numba(bayer, map_x, map_y, rho, float(sigma_v), int(neighbourhood), bool(shared),
                                   _OFFSETS, out)
    for r0 in range(0, h, rows_per_chunk):
        # the chunk's edges reach one row below it
        rows = slice(r0, min(h, r0 + rows_per_chunk + 1))
        sums, vsum = _pair_sums_numpy(bayer, map_x[rows], map_y[rows], float(sigma_v), int(neighbourhood))
        keep = min(rows_per_chunk, h - r0)
        ia = np.clip(np.floor(map_y[r0:r0 + keep] / 2).astype(np.int64), 0, rho.shape[0] - 1)
        ib = np.clip(np.floor(map_x[r0:r0 + keep] / 2).astype(np.int64), 0, rho.shape[1] - 1)
        local = np.moveaxis(rho[ia, ib], (2, 3), (0, 1))                                   # (C, 4q, rows, w)
        numer = np.einsum("cqhw,qdhw->dchw", local, sums[:, :, :keep])
        denom = np.einsum("cqhw,qdhw->dchw", local, vsum[:, :, :keep])
        delta_sq = np.divide(numer, denom, out=np.zeros(numer.shape), where=denom > 1e-12) ** 2
        out[:, :, r0:r0 + keep] = delta_sq.mean(axis=1, keepdims=True) if shared else delta_sq
    return out


# --------------------------------------------------------------------------------------------
# Graph Laplacian L = D - W of the 8-connected graph, applied matrix-free.
# --------------------------------------------------------------------------------------------

def _plane(weights, batch):
    """Weight planes for ``batch`` signals: ``(4, B, h, w)`` view (signal b uses plane b % Bw)."""
    reps = batch // weights.shape[1]
    return weights if reps == 1 else np.tile(weights, (1, reps, 1, 1))


def _laplacian_apply_numpy(x, weights):
    h, w = x.shape[-2:]
    weights = _plane(weights, x.shape[0])
    out = np.zeros_like(x)
    for d, (dy, dx) in enumerate(EDGE_OFFSETS):
        src, dst = edge_slices(h, w, dy, dx)
        src, dst = (Ellipsis,) + src, (Ellipsis,) + dst
        flux = weights[d][src] * (x[src] - x[dst])
        out[src] += flux
        out[dst] -= flux
    return out


def _laplacian_apply_numba(x, weights):
    out = _numba()._system_apply_numba(x, weights, np.float32(1.0), np.empty_like(x))
    out -= x
    return out


def laplacian_apply(x: np.ndarray, weights: np.ndarray, *, backend: str = "auto") -> np.ndarray:
    """``L x`` for a batch of images on 8-connected graphs (3.5).

    Parameters
    ----------
    x : ndarray
        ``(B, h, w)`` float32 signals.
    weights : ndarray
        ``(4, Bw, h, w)`` edge weights, ``weights[d, b, y, x]`` for the edge from
        ``(y, x)`` to ``(y, x) + EDGE_OFFSETS[d]``; entries without a neighbour must be 0.
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    weights = np.ascontiguousarray(weights, dtype=np.float32)
    if use_numba(backend):
        return _laplacian_apply_numba(x, weights)
    return _laplacian_apply_numpy(x, weights)


def laplacian_degree(weights: np.ndarray) -> np.ndarray:
    """The degree ``D_ii = sum_j w_ij`` of every node, ``(Bw, h, w)``."""
    h, w = weights.shape[-2:]
    degree = zeros(weights.shape[1:], weights.dtype)
    for d, (dy, dx) in enumerate(EDGE_OFFSETS):
        src, dst = edge_slices(h, w, dy, dx)
        src, dst = (Ellipsis,) + src, (Ellipsis,) + dst
        degree[src] += weights[d][src]
        degree[dst] += weights[d][src]
    return degree


# --------------------------------------------------------------------------------------------
# Conjugate gradient on (I + mu L) x = b, (3.2)
# --------------------------------------------------------------------------------------------

def _cg_numpy(b, x, weights, mu, tol, maxiter, degree):
    batch = b.shape[0]
    inv_diag = (1.0 / (1.0 + mu * _plane(degree[None], batch)[0])).astype(np.float32)
    mu32 = np.float32(mu)

    def apply(v):
        return v + mu32 * _laplacian_apply_numpy(v, weights)

    r = b - apply(x)
    z = r * inv_diag
    p = z.copy()
    rz = float(np.vdot(r, z))
    b_norm = float(np.linalg.norm(b)) or 1.0
    res = float(np.linalg.norm(r)) / b_norm
    it = 0
    while res > tol and it < maxiter:
        ap = apply(p)
        alpha = rz / float(np.vdot(p, ap))
        x += np.float32(alpha) * p
        r -= np.float32(alpha) * ap
        res = float(np.linalg.norm(r)) / b_norm
        it += 1
        if res <= tol:
            break
        z = r * inv_diag
        rz_new = float(np.vdot(r, z))
        p = z + np.float32(rz_new / rz) * p
        rz = rz_new
    return x, it, res


def conjugate_gradient(b: np.ndarray, x0: np.ndarray, weights: np.ndarray, mu: float, *, tol: float = 1e-4,
                       maxiter: int = 200, backend: str = "auto", workspace: dict | None = None,
                       degree: np.ndarray | None = None) -> tuple[np.ndarray, int, float]:
    """Solve ``(I + mu L) x = b`` (3.2) by Jacobi-preconditioned conjugate gradient.

    All ``B`` systems of the batch are solved as one block-diagonal system (one
    step size for all), from the warm start ``x0``; the relative residual
    ``||b - A x|| / ||b||`` of the whole batch is compared with ``tol``.

    ``workspace``, a dict kept between calls, lets repeated solves of one size reuse
    their work arrays; ``degree``, :func:`laplacian_degree` of ``weights``, lets solves
    on one graph share it.

    Returns
    -------
    x : ndarray
        float32 ``(B, h, w)`` solution.
    iterations : int
    residual : float
        Final relative residual.
    """
    b = np.ascontiguousarray(b, dtype=np.float32)
    x = np.array(x0, dtype=np.float32, order="C", copy=True)
    weights = np.ascontiguousarray(weights, dtype=np.float32)
    degree = laplacian_degree(weights) if degree is None else degree
    if use_numba(backend):
        work = {} if workspace is None else workspace
        if work.get("shape") != b.shape:
            work.clear()
            work.update(shape=b.shape, r=np.empty_like(b), p=np.empty_like(b), ap=np.empty_like(b),
                        parts=[np.empty(b.shape[0] * b.shape[1]) for _ in range(3)])
        degree = degree * np.float32(mu)
        degree += np.float32(1.0)
        inv_diag = np.reciprocal(degree, out=degree)
        x, it, res = _numba()._cg_numba(b, x, weights, inv_diag, np.float32(mu), float(tol), int(maxiter), work["r"], work["p"],
                               work["ap"], *work["parts"])
        return x, int(it), float(res)
    return _cg_numpy(b, x, weights, float(mu), float(tol), int(maxiter), degree)


# --------------------------------------------------------------------------------------------
# Signal-dependent weights (3.5) from the current estimate
# --------------------------------------------------------------------------------------------

def _image_weights_numpy(x, sigma_w, groups, out):
    batch, h, w = x.shape
    planes = batch // groups
    out.fill(0)
    for d, (dy, dx) in enumerate(EDGE_OFFSETS):
        src, dst = edge_slices(h, w, dy, dx)
        diff_sq = (x[(Ellipsis,) + src] - x[(Ellipsis,) + dst]) ** 2
        diff_sq = diff_sq.reshape((groups, planes) + diff_sq.shape[1:]).mean(axis=0)
        out[(d, Ellipsis) + src] = edge_weight(diff_sq, sigma_w)
    return out


def image_weights(x: np.ndarray, sigma_w: float, *, groups: int = 1, backend: str = "auto",
                  out: np.ndarray | None = None) -> np.ndarray:
    """Signal-dependent edge weights ``exp(-(x_i - x_j)^2 / sigma_w^2)`` (3.5).

    With ``groups = G > 1`` the batch is ``G`` blocks of ``B / G`` signals (the
    colour channels) sharing one graph: the squared difference is averaged over
    the blocks and the result has ``B / G`` planes. ``out`` is reused when it fits.
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    if x.shape[0] % groups:
        raise ValueError(f"batch {x.shape[0]} is not a multiple of groups {groups}")
    shape = (4, x.shape[0] // groups) + x.shape[1:]
    if out is None or out.shape != shape or out.dtype != np.float32:
        out = np.empty(shape, np.float32)
    if use_numba(backend):
        return _exp_in_place(_numba()._image_exponents_numba(x, float(sigma_w), int(groups), _OFFSETS, out))
    return _image_weights_numpy(x, float(sigma_w), int(groups), out)


def _exp_in_place(values: np.ndarray) -> np.ndarray:
    """``exp`` of a float32 array in place, in as many threads as numba's (NumPy's vectorised exp on one each)."""
    import numba

    from ._parallel import in_parts

    flat = values.reshape(-1)
    in_parts(lambda start, stop: np.exp(flat[start:stop], out=flat[start:stop]), flat.size,
             min(numba.get_num_threads(), flat.size // 65536))
    return values
