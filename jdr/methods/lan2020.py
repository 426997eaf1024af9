"""Joint demosaicking / rectification by graph Laplacian regularisation (GLR).

The thesis's solver (``lan2020thesis``, Chapter 3 and Algorithm 1; also ``lan2020arxiv``).

For each colour channel c the rectified image x_c solves

    min_x ||H_c y - x||^2 + mu x^T L x   =>   (I + mu L) x = H_c y        (3.1), (3.2)

on the 8-connected graph of the rectified grid, with edge weights
``w_ij = exp(-Delta_ij^2 / sigma_w^2)`` (3.5). In the first iteration Delta_ij is
the maximum-likelihood gradient (3.9) estimated from Bayer pairs near the mapped
points (3.10)-(3.11); afterwards it is ``x_i - x_j`` of the current estimate
(signal-dependent GLR), and the system is solved again (Algorithm 1, lines 9-12).

This module is the fast implementation that users run: the whole image (or all
patches at once) is processed with vectorised or compiled kernels
(:mod:`jdr.methods._glr_kernels`), a matrix-free Jacobi-preconditioned conjugate
gradient and warm starts. :mod:`jdr.methods.lan2020_reference` follows
Algorithm 1 literally and is its oracle.

Choices where the thesis is silent (each a keyword parameter):

- ``H_c`` (``data_term="bayer_bilinear"``): bilinear interpolation of the
  channel-c samples alone at the mapped location: on the R and B sub-lattices
  (spacing 2), and on the quincunx G lattice in 45-degree rotated coordinates. One
  interpolation, as the thesis intends. ``"hql"`` (Malvar-He-Cutler 2004) or
  ``"menon2007"``: that demosaicker, then bilinear remap; a stronger two-step data
  term where noise is low, since it uses the other colours' detail.
- The pair set N_ij (``neighbourhood=4``): the n x n Bayer block whose centre is
  nearest the midpoint of s and t; pairs are horizontally or vertically adjacent
  pixels of each of the four sub-images R, G1, G2, B (2 px apart, thesis Fig. 3.2a).
- The sign of delta: ``y_m - y_n`` with m the pair pixel nearer s; only Delta^2
  enters (3.5).
- rho (``rho="patch"``): the correlation coefficient of the four sub-images over the
  Bayer bounding box of the patch (thesis Fig. 3.3), negative values clipped to 0
  (a negative weight would break the weighted mean (3.9)), 0 for a flat
  sub-image. ``"local"``: the same over a sliding window of ``rho_window`` Bayer
  pixels around each mapped point, for the patch-free solve. ``"none"``: rho = 1.
- Patches (``patch_size``, ``stride``): overlapping patches are solved
  independently (each with its own graph, rho and re-weighting) and averaged where
  they overlap; ``patch_size=None`` solves the whole image as one graph.
- ``graph="per_channel"`` (thesis: one graph per colour) or ``"shared"``: one graph
  for all three channels, from the mean of the per-channel squared gradients
  (a "multi-colour" variant that resists noise better).
- The observation of the re-weighted solves (``fidelity``). Algorithm 1 solves
  (3.2), with ``H_c y`` on the right, in every iteration; read so
  (``fidelity="data"``, config ``thesis_literal``) the re-weighting settles after
  two or three solves, quality falls slightly after that, and York SSIM at
  sigma = 15 stays near 0.76, where the thesis reports PSNR and SSIM rising over 8
  iterations (Fig. 5.1) and SSIM 0.85-0.92 (Table 5.4). Using the previous
  estimate as the observation of the next solve (``fidelity="previous"``,
  iterated GLR filtering as in Pang and Cheung 2017) reproduces both, so the
  ``thesis`` configuration uses it.
- The graph of the first solve (``guide``). The thesis builds it from Bayer-pair
  gradients (``guide="bayer"``). ``guide="nlm"`` builds it from a pilot estimate
  instead, Malvar demosaicking + non-local means + remap (:mod:`.buades2005`),
  with (3.5) on the pilot's differences: the graph then carries the non-local
  evidence a 4-neighbour gradient cannot see, while the solve still starts from
  the data term ``H_c y`` and re-weights from its own estimate (configs ``auto``
  and ``guided``). ``"nlm_bayer"`` (non-local means on the Bayer sub-images) and
  ``"bm3d"`` (:mod:`.dabov2007`) are other pilots.
- The colour prior (``chroma_mu``). With one graph for the three colours, the
  prior ``mu x^T L x`` summed over R, G, B equals the same sum over an orthonormal
  opponent basis (:data:`OPPONENT`: luminance and two colour differences).
  ``chroma_mu`` multiplies the colour differences' term, so the solve is
  ``(I + mu L) z_Y = b_Y`` and ``(I + mu chroma_mu L) z_C = b_C``: the thesis's
  multi-colour GLR, where colour differences are assumed smoother than intensity
  (the reference solves it as one coupled RGB system).

References
----------
- ``lan2020thesis``: F. Lan, "Joint demosaicking / rectification of fisheye camera images
  using multi-color graph Laplacian regularization", MSc thesis, York University, 2020.
- ``lan2020arxiv``: F. Lan, C. Yang, G. Cheung, J. Z. G. Tan, arXiv:2006.11636, 2020.
- J. Pang, G. Cheung, "Graph Laplacian regularization for image denoising:
  analysis in the continuous domain", IEEE TIP 26(4), 2017 (iterated GLR filtering).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import warnings
from dataclasses import asdict, dataclass, fields, replace

import cv2
import numpy as np

from ..cfa import pattern_tile
from ..errors import JdrInputError
from ..maps import remap, source_part
from ..noise import estimate_noise_sigma  # re-exported: it was defined here before jdr 0.2
from ._glr_kernels import (
    EDGE_OFFSETS,
    bayer_gradients_sq,
    conjugate_gradient,
    edge_weight,
    image_weights,
    laplacian_degree,
    pair_sums,
)
from ._options import check_run_options
from ._registry import register_method
from ._same_colour import interpolate_same_colour  # re-exported: H_c y (3.1), shared with the pnp method

__all__ = ["JointConfig", "CONFIGS", "NOISE_AWARE", "GUIDES", "OPPONENT", "auto_config", "guided_config",
           "local_config", "estimate_noise_sigma", "interpolate_same_colour", "subimage_correlations",
           "local_correlations", "rho_table", "joint_rectify", "JointResult", "CGNotConverged", "describe_joint",
           "DESCRIBE_SIGMAS"]

log = logging.getLogger(__name__)

DATA_TERMS = ("bayer_bilinear", "hql", "menon2007", "opencv_ea", "bilinear")
GUIDES = ("bayer", "nlm", "nlm_bayer", "bm3d")


class CGNotConverged(RuntimeWarning):
    """The conjugate gradient stopped at ``cg_maxiter`` above its tolerance."""


@dataclass(frozen=True)
class JointConfig:
    """Parameters of the joint solver.

    Attributes
    ----------
    mu : float
        Weight of the GLR prior in (3.1), > 0.
    sigma_w, sigma_w_refine : float
        Edge-weight scale of (3.5) in the first and in later iterations
        (intensities in [0, 1]).
    sigma_v : float
        Pair-weight scale of (3.11), in Bayer pixels squared.
    iterations : int
        Solves of (3.2), the first with Bayer gradients, then re-weighted.
    patch_size, stride : int or None
        Patch geometry on the rectified grid; ``None`` solves the whole image.
    neighbourhood : int
        Side of the Bayer block N_ij of (3.11).
    rho : {"patch", "local", "none"}
        How the correlation factor of (3.11) is computed.
    rho_window : int
        Window side in Bayer pixels for ``rho="local"``.
    data_term : {"bayer_bilinear", "hql", "menon2007", "opencv_ea", "bilinear"}
        The interpolation H_c of (3.1).
    graph : {"per_channel", "shared"}
        One graph per colour (thesis) or one for all.
    guide : {"bayer", "nlm", "nlm_bayer", "bm3d"}
        Where the first graph comes from: Bayer-pair gradients (3.9)-(3.11), the
        thesis, or the differences of a pilot estimate (whole image only): the
        ``nlm``, ``nlm_bayer`` or ``bm3d`` method.
    fidelity : {"previous", "data"}
        The observation of iterations after the first: the previous estimate
        (iterated GLR filtering; the reading of the thesis that reproduces its
        Fig. 5.1 and Tables 5.3-5.5) or ``H_c y`` every time (the literal (3.2)).
    cg_tol, cg_maxiter : float, int
        Relative residual and iteration cap of each CG solve.
    chroma_tol_ratio : float
        The relative residual of the two colour-difference solves (``chroma_mu`` != 1),
        whose right-hand side is a fraction of the luminance's, as a multiple of ``cg_tol``.
    chroma_mu : float
        Weight of the two colour-difference components of the prior relative to
        luminance (``graph="shared"`` only); 1 is the plain per-channel sum.
    pilot_search : int
        Search window (odd, in sensor pixels) of a non-local-means pilot
        (``guide="nlm"`` or ``"nlm_bayer"``); its cost grows with its area.
    tile_size, tile_overlap : int or None, int
        A whole-image solve (``patch_size=None``) split into tiles of at most
        ``tile_size`` pixels a side, each solved with ``tile_overlap`` pixels of
        margin that are then dropped (the thesis's overlapping patches, large):
        a tile's CG works in cache where a large image's would wait on memory.
        ``None``: one solve over the whole image.
    """

    mu: float = 1.0
    sigma_w: float = 0.035
    sigma_w_refine: float = 0.028
    sigma_v: float = 6.0
    iterations: int = 8
    patch_size: int | None = 32
    stride: int | None = 28
    neighbourhood: int = 4
    rho: str = "patch"
    rho_window: int = 32
    data_term: str = "bayer_bilinear"
    graph: str = "per_channel"
    fidelity: str = "previous"
    guide: str = "bayer"
    cg_tol: float = 1e-4
    cg_maxiter: int = 200
    chroma_tol_ratio: float = 1.0
    chroma_mu: float = 1.0
    pilot_search: int = 21
    tile_size: int | None = None
    tile_overlap: int = 16

    def validate(self) -> "JointConfig":
        """The configuration itself, once every value is checked (:class:`JdrInputError` for one out of range)."""
        for name in ("mu", "sigma_w", "sigma_w_refine", "sigma_v", "cg_tol", "chroma_mu", "chroma_tol_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise JdrInputError(f"joint: {name} must be a finite number > 0, got {value!r}")
        for name in ("iterations", "cg_maxiter", "neighbourhood", "rho_window", "pilot_search"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise JdrInputError(f"joint: {name} must be an integer >= 1, got {value!r}")
        if self.tile_size is not None and not (isinstance(self.tile_size, (int, np.integer)) and self.tile_size >= 64):
            raise JdrInputError(f"joint: tile_size must be an integer >= 64 (or None), got {self.tile_size!r}")
        if not (isinstance(self.tile_overlap, (int, np.integer)) and 0 <= self.tile_overlap <= 256):
            raise JdrInputError(f"joint: tile_overlap must be an integer in 0..256, got {self.tile_overlap!r}")
        if self.tile_size is not None and self.patch_size is not None:
            raise JdrInputError("joint: tile_size splits a whole-image solve; set patch_size=None")
        if self.pilot_search % 2 == 0:
            raise JdrInputError(f"joint: pilot_search must be odd, got {self.pilot_search}")
        if self.neighbourhood < 4 or self.neighbourhood % 2:
            raise JdrInputError(f"joint: neighbourhood must be an even integer >= 4, got {self.neighbourhood}")
        if (self.patch_size is None) != (self.stride is None):
            raise JdrInputError("joint: give both patch_size and stride, or neither")
        if self.patch_size is not None and not (2 <= self.stride <= self.patch_size):
            raise JdrInputError(f"joint: need 2 <= stride <= patch_size, got {self.stride} and {self.patch_size}")
        if self.rho not in ("patch", "local", "none"):
            raise JdrInputError(f"joint: rho must be 'patch', 'local' or 'none', got {self.rho!r}")
        if self.rho == "patch" and self.patch_size is None:
            raise JdrInputError("joint: rho='patch' needs patches; use rho='local' with patch_size=None")
        if self.data_term not in DATA_TERMS:
            raise JdrInputError(f"joint: data_term must be one of {', '.join(DATA_TERMS)}, got {self.data_term!r}")
        if self.fidelity not in ("data", "previous"):
            raise JdrInputError(f"joint: fidelity must be 'data' or 'previous', got {self.fidelity!r}")
        if self.guide not in GUIDES:
            raise JdrInputError(f"joint: guide must be one of {', '.join(GUIDES)}, got {self.guide!r}")
        if self.guide != "bayer" and self.patch_size is not None:
            raise JdrInputError(f"joint: guide={self.guide!r} solves the whole image; set patch_size=None")
        if self.graph not in ("per_channel", "shared"):
            raise JdrInputError(f"joint: graph must be 'per_channel' or 'shared', got {self.graph!r}")
        if self.chroma_mu != 1.0 and self.graph != "shared":
            raise JdrInputError("joint: chroma_mu needs one graph for the three colours (graph='shared')")
        return self


#: Named configurations. ``thesis`` is the faithful one: the thesis's section 5.1
#: parameters for its in-house (York) set. ``thesis_literal`` differs only in
#: ``fidelity="data"``: Algorithm 1 read to the letter.
CONFIGS = {
    "thesis": JointConfig(),
    "thesis_literal": JointConfig(fidelity="data"),
}


def auto_config(sigma: float) -> JointConfig:
    """The default (``config="auto"``): a non-local-means graph, a separate chroma prior, parameters from the noise.

    - Edge scale from the noise (as :func:`local_config`):
      ``sigma_w = 0.25 sqrt(2) max(sigma, 1) / 255``, 1.25 times that after the first
      iteration, so differences well above the noise stay edges.
    - The first graph from a pilot (``guide="nlm"``: Malvar + non-local means +
      remap, :mod:`.buades2005`), whose patch comparisons carry the non-local
      evidence a 4-neighbour Bayer gradient cannot; the solve still starts from the
      data term and re-weights from its own estimate.
    - One graph for the three colours, and the prior (3.1) split into luminance
      and chroma, ``mu (z_Y^T L z_Y + chroma_mu (z_C1^T L z_C1 + z_C2^T L z_C2))``
      with ``z`` in the orthonormal opponent basis :data:`OPPONENT` (the
      "multi-colour" idea of the thesis: colour differences are smoother than
      intensities, so chroma noise is smoothed ``chroma_mu = 5`` times harder).
    - Data term Menon et al. (2007) demosaicking + bilinear remap where the noise is
      low (sigma <= 7.5) and Malvar-He-Cutler (2004) above (it amplifies the noise less).
    - ``mu = 2``, 3 iterations of iterated GLR (``fidelity="previous"``).
    - For speed: the pilot's search window 11 px (``pilot_search``), CG to a relative
      residual of 1e-3 (``cg_tol``; 5 times that for the colour differences, ``chroma_tol_ratio``),
      and images over 512 px solved in 512 px tiles with 16 px margins (``tile_size``).

    Chosen on York frames 0006 and 0010 only; the figures, and the command that made
    them, are in ``docs/guide/joint.md`` ("Tuning record").
    """
    return replace(local_config(sigma), mu=2.0, iterations=3, guide="nlm", chroma_mu=5.0,
                   data_term="menon2007" if sigma <= 7.5 else "hql", pilot_search=11, cg_tol=1e-3,
                   chroma_tol_ratio=5.0, tile_size=512)


def guided_config(sigma: float) -> JointConfig:
    """``config="guided"``: :func:`local_config` with the first graph from a non-local-means pilot.

    ``guide="nlm"``, ``mu = 2`` and 4 iterations: the best configuration of jdr 0.1,
    chosen on York frames 0006 and 0010 (``docs/guide/joint.md``, "Tuning record").
    """
    return replace(local_config(sigma), mu=2.0, iterations=4, guide="nlm")


def local_config(sigma: float) -> JointConfig:
    """``config="local"`` (the default before jdr 0.2): the graph from Bayer-pair gradients, parameters from the noise.

    The thesis uses one mu and one sigma_w at every noise level, which smooths
    clean images for nothing and noisy ones too little. Here the edge scale follows
    the noise: the difference of two noisy samples has standard deviation
    ``sqrt(2) sigma``, and ``sigma_w = 0.25 sqrt(2) max(sigma, 1) / 255`` (1.25 times
    that after the first iteration), so differences well above the noise are kept
    as edges and those at its level are smoothed; at sigma = 0 nearly every weight
    vanishes and the result is the data term. The data term is Malvar-He-Cutler
    demosaicking + bilinear remap (``hql``), one shared graph for the three colours,
    rho from a 32 px window, the whole image at once, ``mu = 1`` and 8 iterations of
    iterated GLR (``fidelity="previous"``). Chosen on York frames 0006 and 0010 and
    three planes of :mod:`jdr.synthetic` (``docs/guide/joint.md``, "Tuning record").
    """
    s = max(float(sigma), 1.0) * np.sqrt(2.0) / 255.0
    return JointConfig(mu=1.0, sigma_w=0.25 * s, sigma_w_refine=1.25 * 0.25 * s, iterations=8, patch_size=None,
                       stride=None, rho="local", graph="shared", data_term="hql", fidelity="previous")


#: The named configurations whose parameters follow the noise level.
NOISE_AWARE = {"auto": auto_config, "guided": guided_config, "local": local_config}


# --------------------------------------------------------------------------------------------
# Data term H_c y
# --------------------------------------------------------------------------------------------

def _data_term(bayer, map_x, map_y, pattern, kind, *, malvar=None):
    """H_c y of (3.1): same-colour interpolation, or a demosaicker followed by a bilinear remap.

    ``malvar``: the mosaic's Malvar demosaick, when it is already at hand, for ``kind="hql"``.
    """
    if kind == "bayer_bilinear":
        return interpolate_same_colour(bayer, map_x, map_y, pattern)
    from .baselines import demosaick

    if kind == "hql" and malvar is not None:
        rgb = malvar
    else:
        rgb = demosaick(bayer, pattern, algorithm="malvar2004" if kind == "hql" else kind)
    return np.ascontiguousarray(np.moveaxis(remap(rgb, map_x, map_y), -1, 0))


# --------------------------------------------------------------------------------------------
# Correlation factor rho of (3.11)
# --------------------------------------------------------------------------------------------

def _subimage_indices(pattern):
    """Tile positions (q = 2 * row + col) of R, G1, G2, B; G1 shares R's row."""
    tile = pattern_tile(pattern).ravel()
    q_r, q_b = int(np.nonzero(tile == 0)[0][0]), int(np.nonzero(tile == 2)[0][0])
    greens = [int(q) for q in np.nonzero(tile == 1)[0]]
    g1 = next(q for q in greens if q // 2 == q_r // 2)
    g2 = next(q for q in greens if q != g1)
    return q_r, g1, g2, q_b


def subimage_correlations(bayer: np.ndarray, boxes: np.ndarray, pattern: str = "RGGB") -> np.ndarray:
    """Correlation coefficients between sub-images R, G1, G2, B over boxes (thesis Fig. 3.3).

    Parameters
    ----------
    bayer : ndarray
        The mosaic.
    boxes : ndarray
        ``(..., 4)`` integer boxes ``(a0, a1, b0, b1)`` in sub-image rows and columns
        (half-resolution), half-open.

    Returns
    -------
    ndarray
        ``(..., 4, 4)`` matrix ``corr[q, q']`` in tile positions q; 0 where a
        sub-image is flat in the box. Computed from summed-area tables, so the cost
        does not depend on the box size.
    """
    h, w = bayer.shape
    subs = np.stack([bayer[qy:h - 1 + qy:2, qx:w - 1 + qx:2] for qy in (0, 1) for qx in (0, 1)]).astype(np.float64)

    def table(a):
        t = np.zeros((a.shape[-2] + 1, a.shape[-1] + 1))
        t[1:, 1:] = a.cumsum(-2).cumsum(-1)
        return t

    boxes = np.asarray(boxes, dtype=np.int64)
    a0, a1, b0, b1 = (boxes[..., k] for k in range(4))

    def box_sum(t):
        return t[a1, b1] - t[a0, b1] - t[a1, b0] + t[a0, b0]

    count = ((a1 - a0) * (b1 - b0)).astype(np.float64)
    mean = [box_sum(table(subs[q])) / count for q in range(4)]
    corr = np.zeros(boxes.shape[:-1] + (4, 4))
    var = [np.maximum(box_sum(table(subs[q] ** 2)) / count - mean[q] ** 2, 0.0) for q in range(4)]
    for q in range(4):
        corr[..., q, q] = 1.0
        for r in range(q + 1, 4):
            cov = box_sum(table(subs[q] * subs[r])) / count - mean[q] * mean[r]
            denom = np.sqrt(var[q] * var[r])
            value = np.divide(cov, denom, out=np.zeros_like(cov), where=denom > 1e-12)
            corr[..., q, r] = corr[..., r, q] = np.clip(value, -1.0, 1.0)
    return corr


def rho_table(corr: np.ndarray, pattern: str = "RGGB") -> np.ndarray:
    """Rho for each target channel (R, G, B) and pair sub-image q, from sub-image correlations.

    Red and blue use their correlation with each sub-image (1 with themselves);
    green uses 1 for G1 and G2 and ``max(rho_G1, rho_G2)`` against R and B (thesis
    section 3.4). Negative correlations are clipped to 0.

    Returns
    -------
    ndarray
        ``(..., 3, 4)``.
    """
    q_r, g1, g2, q_b = _subimage_indices(pattern)
    corr = np.clip(corr, 0.0, 1.0)
    rho = np.empty(corr.shape[:-2] + (3, 4))
    rho[..., 0, :] = corr[..., q_r, :]
    rho[..., 2, :] = corr[..., q_b, :]
    rho[..., 1, g1] = rho[..., 1, g2] = 1.0
    rho[..., 1, q_r] = np.maximum(corr[..., q_r, g1], corr[..., q_r, g2])
    rho[..., 1, q_b] = np.maximum(corr[..., q_b, g1], corr[..., q_b, g2])
    return rho


def local_correlations(bayer: np.ndarray, window: int) -> np.ndarray:
    """Sub-image correlations over a sliding window, at every sub-image pixel.

    The same coefficients as :func:`subimage_correlations`, over a square of about
    ``window`` Bayer pixels (``window // 2`` sub-image pixels, reflected at the
    border), computed with box filters. Returns ``(h / 2, w / 2, 4, 4)``.
    """
    h, w = bayer.shape
    subs = [np.ascontiguousarray(bayer[qy:h - 1 + qy:2, qx:w - 1 + qx:2], dtype=np.float32)
            for qy in (0, 1) for qx in (0, 1)]
    k = max(2, window // 2)

    def mean(a):
        return cv2.blur(a, (k, k), borderType=cv2.BORDER_REFLECT).astype(np.float64)

    means = [mean(sub) for sub in subs]
    var = [np.maximum(mean(sub * sub) - m * m, 0.0) for sub, m in zip(subs, means)]
    corr = np.zeros(subs[0].shape + (4, 4))
    for q in range(4):
        corr[..., q, q] = 1.0
        for r in range(q + 1, 4):
            cov = mean(subs[q] * subs[r]) - means[q] * means[r]
            denom = np.sqrt(var[q] * var[r])
            value = np.divide(cov, denom, out=np.zeros_like(cov), where=denom > 1e-10)
            corr[..., q, r] = corr[..., r, q] = np.clip(value, -1.0, 1.0)
    return corr


def _local_rho_table(bayer, window, pattern):
    """Rho of (3.11) from the window around each sub-image pixel: ``(h / 2, w / 2, 3, 4)``."""
    return rho_table(local_correlations(bayer, window), pattern).astype(np.float32)


def _rho_lookup(table, map_x, map_y):
    """Rho at every rectified pixel from a sub-image-resolution table: ``(3, 4, h, w)``."""
    a = np.clip(np.floor(map_y / 2).astype(np.int64), 0, table.shape[0] - 1)
    b = np.clip(np.floor(map_x / 2).astype(np.int64), 0, table.shape[1] - 1)
    return np.ascontiguousarray(np.moveaxis(table[a, b], (2, 3), (0, 1)))


def _patch_boxes(map_x, map_y, shape, origins, size, reach):
    """Sub-image bounding boxes of the Bayer region each patch reads (thesis: the M-pixel patch y)."""
    h, w = shape
    boxes = []
    for oy, ox in origins:
        px = map_x[oy:oy + size, ox:ox + size]
        py = map_y[oy:oy + size, ox:ox + size]
        boxes.append([np.floor((py.min() - reach) / 2), np.ceil((py.max() + reach) / 2) + 1,
                      np.floor((px.min() - reach) / 2), np.ceil((px.max() + reach) / 2) + 1])
    boxes = np.array(boxes, dtype=np.int64)
    boxes[:, :2] = np.clip(boxes[:, :2], 0, h // 2)
    boxes[:, 2:] = np.clip(boxes[:, 2:], 0, w // 2)
    boxes[:, 1] = np.maximum(boxes[:, 1], boxes[:, 0] + 1)
    boxes[:, 3] = np.maximum(boxes[:, 3], boxes[:, 2] + 1)
    return boxes


# --------------------------------------------------------------------------------------------
# Graph weights and the solve
# --------------------------------------------------------------------------------------------

def _patch_origins(length, size, stride):
    if size >= length:
        return [0]
    starts = list(range(0, length - size + 1, stride))
    if starts[-1] != length - size:
        starts.append(length - size)
    return starts


@dataclass
class JointResult:
    """Output of :func:`joint_rectify`: the image and what happened on the way."""

    image: np.ndarray
    config: JointConfig
    sigma: float | None
    trace: list[dict]


def _to_patches(a, origins_y, origins_x, size):
    """``(..., H, W)`` -> ``(..., P, size, size)`` stacked patches."""
    return np.stack([a[..., oy:oy + size, ox:ox + size] for oy in origins_y for ox in origins_x], axis=-3)


def _from_patches(patches, origins_y, origins_x, size, shape):
    """Average overlapping patches ``(C, P, s, s)`` back into ``(C, H, W)``."""
    out = np.zeros(patches.shape[:1] + shape, np.float64)
    count = np.zeros(shape, np.float64)
    k = 0
    for oy in origins_y:
        for ox in origins_x:
            out[:, oy:oy + size, ox:ox + size] += patches[:, k]
            count[oy:oy + size, ox:ox + size] += 1
            k += 1
    return (out / count).astype(np.float32)


@dataclass(frozen=True)
class _Layout:
    """How the signals of a solve are laid out: ``(3 P, hh, ww)``, channel-major.

    ``P`` patches of side ``hh = ww = size`` at ``origins`` (the thesis's overlapping
    patches), or ``P = 1`` for the whole ``h x w`` image (``origins`` None).
    """

    p_count: int
    hh: int
    ww: int
    groups: int
    origins: tuple[list[int], list[int], int] | None = None


def joint_rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, pattern: str = "RGGB",
                  sigma: float | None = None, config: str | JointConfig = "auto", reference: np.ndarray | None = None,
                  backend: str = "auto", **overrides) -> JointResult:
    """Algorithm 1 of the thesis on a whole mosaic; see the module docstring.

    The graph and the observations are built (:func:`_build_problem`), then (3.2) is
    solved and re-weighted ``iterations`` times (:func:`_solve`).

    Parameters
    ----------
    bayer : ndarray
        float32 mosaic in [0, 1] (validated by :func:`jdr.rectify`).
    map_x, map_y : ndarray
        Reverse map onto the rectified grid.
    pattern : str
        Bayer pattern.
    sigma : float, optional
        Noise level in 8-bit units; estimated with :func:`estimate_noise_sigma`
        when omitted and the configuration follows the noise (:data:`NOISE_AWARE`).
    config : {"auto", "guided", "local", "thesis", "thesis_literal"} or JointConfig
        Named configuration; ``overrides`` replace single fields.
    reference : ndarray, optional
        Ground-truth ``h x w x 3`` image: the trace then holds PSNR and SSIM per
        iteration (thesis Fig. 5.1).
    backend : {"auto", "numba", "numpy"}
        Kernel implementation.

    Returns
    -------
    JointResult
    """
    start = time.perf_counter()
    if config in NOISE_AWARE and sigma is None:
        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    cfg = resolve_config(config, sigma, overrides, backend=backend)
    b_flat, weights, layout = _build_problem(bayer, map_x, map_y, pattern, sigma, cfg, backend)
    image, trace = _solve(b_flat, weights, layout, map_x.shape, cfg, backend, reference, start)
    return JointResult(image=image, config=cfg, sigma=sigma, trace=trace)


# --------------------------------------------------------------------------------------------
# The graph of the first solve and the observations H_c y
# --------------------------------------------------------------------------------------------

def _build_problem(bayer, map_x, map_y, pattern, sigma, cfg, backend):
    """The observations ``H_c y`` (3.1), the first graph's edge weights (3.5) and their :class:`_Layout`.

    The observations are ``(3 P, hh, ww)`` float32, in the opponent basis where ``chroma_mu`` != 1.
    """
    malvar = None
    if cfg.guide in _LOCAL_PILOTS:  # the pilot and the data term read only the part of the mosaic the map reaches
        bayer, map_x, map_y = _source_part(bayer, map_x, map_y, cfg)
    if cfg.guide == "nlm" and cfg.data_term == "hql":  # the pilot and the data term share one Malvar demosaick
        from .baselines import demosaick

        malvar = demosaick(bayer, pattern, algorithm="malvar2004")
    b_full = _data_term(bayer, map_x, map_y, pattern, cfg.data_term, malvar=malvar)       # (3, h, w)
    groups = 3 if cfg.graph == "shared" else 1
    if cfg.guide != "bayer":
        b, weights, origins = b_full[:, None], _pilot_weights(bayer, map_x, map_y, pattern, sigma, cfg, groups,
                                                              malvar, backend), None
    elif cfg.patch_size is None:
        b, weights, origins = b_full[:, None], _bayer_weights(bayer, map_x, map_y, pattern, cfg, groups,
                                                              backend), None
    else:
        b, weights, origins = _patch_problem(bayer, map_x, map_y, pattern, cfg, groups, backend, b_full)
    del malvar
    _, p_count, hh, ww = b.shape
    layout = _Layout(p_count, hh, ww, groups, origins)
    b_flat = np.ascontiguousarray(b.reshape(3 * p_count, hh, ww), dtype=np.float32)
    if cfg.chroma_mu != 1.0:  # solve for luminance and two chroma differences, each with its own mu
        b_flat = _to_opponent(b_flat, p_count)
    return b_flat, weights, layout


#: The pilots whose reach into the mosaic is known (:func:`_pilot_reach`): the data term and they run on its part.
_LOCAL_PILOTS = ("nlm", "nlm_bayer")
#: The reach of the demosaickers of the data terms (Menon 2007's is the widest: 5-tap filters, a 5 x 5
#: classifier and a refining step) plus that of the remap (cubic at most).
_DATA_REACH = 10


def _pilot_reach(cfg) -> int:
    """How far (px of the mosaic) a pilot's output pixel reaches into its input.

    ``nlm_bayer`` works on half-resolution sub-images, so twice its filter's reach.
    """
    from .buades2005 import BAYER_TEMPLATE, RGB_TEMPLATE, nlm_reach

    if cfg.guide == "nlm":
        return nlm_reach(cfg.pilot_search, RGB_TEMPLATE)
    return 2 * nlm_reach(cfg.pilot_search, BAYER_TEMPLATE)


def _source_part(bayer, map_x, map_y, cfg):
    """The mosaic's part the map reads (:func:`jdr.maps.source_part`), wide enough for the pilot and the data term.

    The pilot and the data term computed on it are those of the whole mosaic (their filters reach no
    further), at the cost of the part: a fisheye to pinhole map reads about 40 % of the fisheye.
    """
    return source_part(bayer, map_x, map_y, margin=_DATA_REACH + _pilot_reach(cfg))


def _pilot_weights(bayer, map_x, map_y, pattern, sigma, cfg, groups, malvar, backend):
    """Edge weights (3.5) from a pilot estimate's differences (``guide`` != ``"bayer"``): ``(8, g, h, w)``."""
    pilot = _pilot(cfg.guide, bayer, map_x, map_y, pattern, sigma, malvar=malvar, search_window=cfg.pilot_search)
    pilot = np.ascontiguousarray(np.moveaxis(pilot, -1, 0), dtype=np.float32)
    return image_weights(pilot, cfg.sigma_w, groups=groups, backend=backend)


def _bayer_weights(bayer, map_x, map_y, pattern, cfg, groups, backend):
    """Edge weights (3.5) of the whole image from Bayer-pair gradients (3.9)-(3.11)."""
    rho = _local_rho_table(bayer, cfg.rho_window, pattern) if cfg.rho == "local" else \
        np.ones((1, 1, 3, 4), np.float32)
    delta_sq = bayer_gradients_sq(bayer, map_x, map_y, rho, sigma_v=cfg.sigma_v, neighbourhood=cfg.neighbourhood,
                                  shared=groups > 1, backend=backend)                      # (4d, 1 | 3, h, w)
    h, w = map_x.shape
    return edge_weight(delta_sq.reshape(4, -1, h, w), cfg.sigma_w)


def _patch_problem(bayer, map_x, map_y, pattern, cfg, groups, backend, b_full):
    """The thesis's overlapping patches.

    Observations ``(3, P, s, s)``, edge weights (3.5) from each patch's own Bayer-pair gradients and rho
    (3.9)-(3.11), and the patch origins.
    """
    h, w = map_x.shape
    size = min(cfg.patch_size, h, w)
    oys, oxs = _patch_origins(h, size, cfg.stride), _patch_origins(w, size, cfg.stride)
    rho_of_band = _patch_rho(bayer, map_x, map_y, pattern, cfg, oys, oxs, size)
    n_x = len(oxs)
    delta_sq = np.empty((4, 1 if groups > 1 else 3, len(oys) * n_x, size, size), np.float32)
    # One band of patches at a time: a patch's edges stay inside its band, so the band's pair
    # sums are all it needs, and memory stays that of one band.
    for iy, oy in enumerate(oys):
        band = slice(oy, oy + size)
        sums, vsum = pair_sums(bayer, map_x[band], map_y[band], sigma_v=cfg.sigma_v,
                               neighbourhood=cfg.neighbourhood, backend=backend)         # (4q, 4d, s, w)
        s_p, v_p = _to_patches(sums, [0], oxs, size), _to_patches(vsum, [0], oxs, size)  # (4q, 4d, nx, s, s)
        rho_p = rho_of_band(iy, band)
        # (3.9) with the rho of (3.11): Delta_c = sum_q rho_cq S_q / sum_q rho_cq V_q, per direction d.
        numer = np.einsum("cq...,qd...->dc...", rho_p, s_p)
        denom = np.einsum("cq...,qd...->dc...", rho_p, v_p)
        band_sq = np.divide(numer, denom, out=np.zeros(numer.shape, np.float32), where=denom > 1e-12) ** 2
        delta_sq[:, :, iy * n_x:(iy + 1) * n_x] = band_sq.mean(axis=1, keepdims=True) if groups > 1 else band_sq
    weights = edge_weight(delta_sq.reshape(4, -1, size, size), cfg.sigma_w)
    return _to_patches(b_full, oys, oxs, size), weights, (oys, oxs, size)


def _patch_rho(bayer, map_x, map_y, pattern, cfg, oys, oxs, size):
    """``rho_of_band(iy, band)``: rho of (3.11) for the patches of band ``iy``, ``(3, 4q, nx | 1, ...)``."""
    n_x = len(oxs)
    if cfg.rho == "patch":
        origins = [(oy, ox) for oy in oys for ox in oxs]
        boxes = _patch_boxes(map_x, map_y, bayer.shape, origins, size, reach=cfg.neighbourhood)
        rho_all = np.moveaxis(rho_table(subimage_correlations(bayer, boxes, pattern), pattern), 0, -1)
        rho_all = rho_all[..., None, None].astype(np.float32)                            # (3, 4q, P, 1, 1)
        return lambda iy, band: rho_all[:, :, iy * n_x:(iy + 1) * n_x]
    if cfg.rho == "local":
        table = _local_rho_table(bayer, cfg.rho_window, pattern)
        return lambda iy, band: _to_patches(_rho_lookup(table, map_x[band], map_y[band]), [0], oxs, size)
    ones = np.ones((3, 4, 1, 1, 1), np.float32)
    return lambda iy, band: ones


# --------------------------------------------------------------------------------------------
# The solve: (3.2), re-weighted from the estimate (Algorithm 1, lines 9-12)
# --------------------------------------------------------------------------------------------

def _solve(b_flat, weights, layout, shape, cfg, backend, reference, start):
    """Solve (3.2) ``cfg.iterations`` times, re-weighting the graph from each estimate.

    Returns the ``h x w x 3`` image in [0, 1] and the per-iteration trace (CG steps,
    residual, seconds since ``start``, and PSNR / SSIM against ``reference`` when given).
    """
    from ..metrics import psnr, ssim

    # Tiles of a whole-image solve, each solved on its own so that its CG runs in cache.
    tiles = _tiles(layout.hh, layout.ww, cfg.tile_size, cfg.tile_overlap) \
        if layout.origins is None and cfg.tile_size else \
        [((slice(0, layout.hh), slice(0, layout.ww)), (slice(0, layout.hh), slice(0, layout.ww)))]
    states = [_tile_state(b_flat, weights, outer, len(tiles)) for outer, _ in tiles]
    del weights, b_flat
    trace = []
    for iteration in range(1, cfg.iterations + 1):
        cg_iterations, residual, short = 0, 0.0, None
        for state in states:
            steps, tile_residual, tile_short = _solve_tile(state, iteration, cfg, layout, backend)
            if not np.isfinite(state["x"]).all():
                raise RuntimeError("joint: the CG produced non-finite values")
            cg_iterations, residual, short = cg_iterations + steps, max(residual, tile_residual), short or tile_short
        if short:
            warnings.warn(f"joint: CG did not converge in iteration {iteration}: relative residual {short[0]:.2e} "
                          f"after {cg_iterations} steps (tolerance {short[1]:g})", CGNotConverged, stacklevel=3)
        entry = dict(iteration=iteration, cg_iterations=cg_iterations, residual=residual,
                     seconds=time.perf_counter() - start)
        if reference is not None:
            image = _estimate(states, tiles, layout, shape, cfg)
            entry.update(psnr=psnr(reference, image), ssim=ssim(reference, image))
        log.debug("joint iteration %s", entry)
        trace.append(entry)
    return _estimate(states, tiles, layout, shape, cfg), trace


def _tile_state(b_flat, weights, outer, count):
    """One tile's solver state: its observations, estimate, weights and CG workspaces."""
    tile_weights = weights if count == 1 else np.ascontiguousarray(weights[(Ellipsis,) + outer])
    _zero_missing_edges(tile_weights)
    tile_b = np.ascontiguousarray(b_flat[(Ellipsis,) + outer])
    return dict(b=tile_b, x=tile_b.copy(), weights=tile_weights, work={}, chroma_work={})


def _solve_tile(state, iteration, cfg, layout, backend):
    """One solve of (3.2) on one tile.

    Returns the CG steps, the largest relative residual, and ``(residual, tolerance)`` of a solve that stopped
    above its tolerance (None where none did).
    """
    b_t, x_t, w_t, n = state["b"], state["x"], state["weights"], layout.p_count
    if iteration > 1:  # signal-dependent GLR: weights from the current estimate (Algorithm 1, line 11)
        # (in the opponent basis too: the channels' mean squared difference is the same in either)
        w_t = state["weights"] = image_weights(x_t, cfg.sigma_w_refine, groups=layout.groups, backend=backend,
                                               out=w_t)
    target = b_t if cfg.fidelity == "data" or iteration == 1 else x_t
    if cfg.chroma_mu != 1.0:  # the same graph, mu for luminance and mu * chroma_mu for the two colour differences
        degree = laplacian_degree(w_t)
        luma, *luma_stats = conjugate_gradient(target[:n], x_t[:n], w_t, cfg.mu, tol=cfg.cg_tol,
                                               maxiter=cfg.cg_maxiter, backend=backend, workspace=state["work"],
                                               degree=degree)
        chroma_tol = cfg.cg_tol * cfg.chroma_tol_ratio
        chroma, *chroma_stats = conjugate_gradient(target[n:], x_t[n:], w_t, cfg.mu * cfg.chroma_mu,
                                                   tol=chroma_tol, maxiter=cfg.cg_maxiter, backend=backend,
                                                   workspace=state["chroma_work"], degree=degree)
        state["x"] = np.concatenate([luma, chroma])
        short = next(((res, tol) for res, tol in ((luma_stats[1], cfg.cg_tol), (chroma_stats[1], chroma_tol))
                      if res > tol), None)
        return luma_stats[0] + chroma_stats[0], max(luma_stats[1], chroma_stats[1]), short
    state["x"], steps, residual = conjugate_gradient(target, x_t, w_t, cfg.mu, tol=cfg.cg_tol,
                                                     maxiter=cfg.cg_maxiter, backend=backend,
                                                     workspace=state["work"])
    return steps, residual, (residual, cfg.cg_tol) if residual > cfg.cg_tol else None


def _estimate(states, tiles, layout, shape, cfg):
    """The current estimate as an ``h x w x 3`` RGB image in [0, 1]."""
    opponent = cfg.chroma_mu != 1.0
    if layout.origins is not None:  # the thesis's patches, averaged where they overlap
        x = states[0]["x"]
        oys, oxs, size = layout.origins
        return _assemble(_from_opponent(x, layout.p_count) if opponent else x, 3, layout.p_count, layout.hh,
                         layout.ww, oys, oxs, size, shape)
    # Tile by tile, straight into the image: no full-size temporaries.
    image = np.empty((layout.hh, layout.ww, 3), np.float32)
    to_rgb = OPPONENT.T.astype(np.float32) if opponent else np.eye(3, dtype=np.float32)
    for (outer, inner), state in zip(tiles, states, strict=True):
        core = state["x"][(slice(None),) + _within(inner, outer)]
        # planar products, then one transposing copy: a channel-last einsum is 8 times slower, and a
        # BLAS product leaves its threads spinning against numba's
        rgb = sum(to_rgb[:, k, None, None] * core[k] for k in range(3))
        image[inner] = rgb.transpose(1, 2, 0)
    return np.clip(image, 0.0, 1.0, out=image)


def _pilot(guide, bayer, map_x, map_y, pattern, sigma, *, malvar=None, search_window=21):
    """The pilot estimate whose differences give the first graph (``guide``); ``malvar``.

    The mosaic's Malvar demosaick, when it is already at hand, for the ``nlm`` pilot; ``search_window``: that of a
    non-local-means pilot.
    """
    if guide == "nlm":
        from .buades2005 import denoise_rgb, nlm

        if malvar is None:
            return nlm(bayer, map_x, map_y, pattern=pattern, sigma=sigma, search_window=search_window)
        return remap(denoise_rgb(malvar, sigma, search_window=search_window), map_x, map_y)
    if guide == "nlm_bayer":
        from .buades2005 import nlm_bayer

        return nlm_bayer(bayer, map_x, map_y, pattern=pattern, sigma=sigma, search_window=search_window)
    from .dabov2007 import bm3d_rectify

    return bm3d_rectify(bayer, map_x, map_y, pattern=pattern, sigma=sigma)


def resolve_config(config: str | JointConfig, sigma: float | None, overrides: dict, *,
                   backend: str = "auto") -> JointConfig:
    """The validated :class:`JointConfig` of a named ``config`` (or a given one) with ``overrides``.

    ``auto``, ``guided`` and ``local`` need ``sigma``. Raises :class:`JdrInputError` for an
    unknown config, field or backend and for invalid values.
    """
    if isinstance(config, JointConfig):
        cfg = config
    elif isinstance(config, str) and config in NOISE_AWARE:
        cfg = NOISE_AWARE[config](sigma)
    elif isinstance(config, str) and config in CONFIGS:
        cfg = CONFIGS[config]
    else:
        raise JdrInputError(f"joint: unknown config {config!r} (known: {', '.join([*NOISE_AWARE, *CONFIGS])})")
    unknown = set(overrides) - set(asdict(cfg))
    if unknown:
        raise JdrInputError(f"joint: no parameter {', '.join(sorted(unknown))}")
    patch = overrides.get("patch_size")
    if patch is not None:
        if not isinstance(patch, (int, np.integer)) or isinstance(patch, bool) or patch < 2:
            raise JdrInputError(f"joint: patch_size must be an integer >= 2 (0 or None: no patches), got {patch!r}")
        whole = {name: overrides.get(name, getattr(cfg, name)) for name in ("tile_size", "guide")}
        if cfg.patch_size is None and (whole["tile_size"] is not None or whole["guide"] != "bayer"):
            name = config if isinstance(config, str) else "the given config"
            why = ([f"tile_size={whole['tile_size']}"] if whole["tile_size"] is not None else []) + (
                [f"guide={whole['guide']!r}"] if whole["guide"] != "bayer" else [])
            raise JdrInputError(f"joint: patch_size={patch} asks for a patch solve, but config={name} solves the "
                                f"whole image ({', '.join(why)}); use config=local or config=thesis for patches")
    if overrides:
        cfg = replace(cfg, **overrides)
    cfg.validate()
    if backend not in ("auto", "numba", "numpy"):
        raise JdrInputError(f"joint: backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    return cfg


def _patch_overrides(overrides: dict) -> dict:
    """``patch_size=0`` means no patches; a patch size alone gets stride = patch size."""
    overrides = dict(overrides)
    if overrides.get("patch_size", None) == 0:
        overrides["patch_size"] = None
        overrides.setdefault("stride", None)
    elif overrides.get("patch_size") and "stride" not in overrides:
        overrides["stride"] = overrides["patch_size"]
    return overrides


def check_joint_options(params: dict) -> None:
    """Refuse bad ``joint`` options before any work (the registry's ``check_options``)."""
    params = check_run_options(params, "joint", run_options=("vst", "trace", "reference"))
    config, backend = params.pop("config", "auto"), params.pop("backend", "auto")
    # The named noise-aware configs depend on sigma only through sigma_w: any sigma checks the rest.
    resolve_config(config, 10.0, _patch_overrides(params), backend=backend)


#: Orthonormal opponent basis: luminance (R + G + B) / sqrt 3, chroma (R - B) / sqrt 2 and
#: (R - 2G + B) / sqrt 6. Orthonormal, so ||H y - x||^2 and a shared graph's weights are unchanged.
OPPONENT = np.array([[1, 1, 1], [1, 0, -1], [1, -2, 1]], np.float64) / np.sqrt([[3.0], [2.0], [6.0]])


def _to_opponent(x, p_count):
    """``(3 P, h, w)`` channel-major RGB -> the same layout in the :data:`OPPONENT` basis."""
    shaped = x.reshape((3, p_count) + x.shape[1:])
    return np.ascontiguousarray(np.einsum("kc,c...->k...", OPPONENT.astype(np.float32), shaped).reshape(x.shape))


def _from_opponent(x, p_count):
    shaped = x.reshape((3, p_count) + x.shape[1:])
    return np.ascontiguousarray(np.einsum("kc,k...->c...", OPPONENT.astype(np.float32), shaped).reshape(x.shape))


def _zero_missing_edges(weights):
    """Zero the weights of edges that leave the grid (their slots exist but have no neighbour)."""
    h, w = weights.shape[-2:]
    for d, (dy, dx) in enumerate(EDGE_OFFSETS):
        if dy:
            weights[d, :, h - dy:, :] = 0.0
        if dx > 0:
            weights[d, :, :, w - dx:] = 0.0
        elif dx < 0:
            weights[d, :, :, :-dx] = 0.0


def _tiles(h, w, size, overlap):
    """``(outer, inner)`` slice pairs.

    Inner tiles of near-equal sides <= ``size`` that cover the ``h x w`` grid, each inside an outer one
    ``overlap`` pixels larger on every side.
    """
    def spans(length):
        count = -(-length // size)
        edges = [round(i * length / count) for i in range(count + 1)]
        return [(slice(max(a - overlap, 0), min(b + overlap, length)), slice(a, b)) for a, b in zip(edges, edges[1:])]

    return [((oy, ox), (iy, ix)) for oy, iy in spans(h) for ox, ix in spans(w)]


def _within(inner, outer):
    """``inner``'s slices relative to the start of ``outer``'s."""
    return tuple(slice(i.start - o.start, i.stop - o.start) for i, o in zip(inner, outer))


def _assemble(x, c, p_count, hh, ww, oys, oxs, size, shape):
    """The thesis's overlapping patches ``(c P, s, s)`` averaged into an ``h x w x c`` image in [0, 1]."""
    full = _from_patches(x.reshape(c, p_count, hh, ww), oys, oxs, size, shape)
    return np.clip(np.moveaxis(full, 0, -1), 0.0, 1.0)


def joint_citations(params: dict) -> tuple[str, ...]:
    """The works a ``joint`` run rests on: the thesis and paper, and its data term's and pilot's papers."""
    config = params.get("config", "auto")
    keys = ["lan2020thesis", "lan2020arxiv"]
    terms = {"hql": ["malvar2004", "colour_demosaicing"], "menon2007": ["menon2007", "colour_demosaicing"],
             "bilinear": ["colour_demosaicing"], "opencv_ea": ["bradski2000opencv"]}
    default_term = {"auto": "menon2007+hql", "guided": "hql", "local": "hql"}.get(config, "bayer_bilinear")
    for term in params.get("data_term", default_term).split("+"):
        keys += terms.get(term, [])
    guide = params.get("guide", "nlm" if config in ("auto", "guided") else "bayer")
    if guide != "bayer":  # every pilot demosaicks with Malvar
        keys += ["malvar2004", "colour_demosaicing"]
        keys += ["dabov2007"] if guide == "bm3d" else ["buades2005", "bradski2000opencv"]
    return tuple(dict.fromkeys(keys))


#: The noise levels (8-bit units) at which :func:`describe_joint` resolves a named configuration:
#: around every threshold of :func:`auto_config` and over the sigmas a run may see.
DESCRIBE_SIGMAS = (0.0, 1.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 50.0)


def describe_joint(params: dict) -> dict:
    """``{"resolved": digest}``: a fingerprint of the configuration a ``joint`` spec resolves to.

    A name such as ``config="auto"`` means other parameters when a default changes;
    the digest (12 hex digits of SHA-256 over the resolved :class:`JointConfig` at each
    of :data:`DESCRIBE_SIGMAS`) changes with them, so ``jdr bench`` can tell the rows of
    the old default from the new.
    """
    params = dict(params)
    for name in ("trace", "reference", "vst", "backend"):
        params.pop(name, None)
    config = params.pop("config", "auto")
    overrides = _patch_overrides(params)
    sigmas = DESCRIBE_SIGMAS if isinstance(config, str) and config in NOISE_AWARE else (None,)
    resolved = [asdict(resolve_config(config, sigma, overrides)) for sigma in sigmas]
    text = json.dumps(resolved, sort_keys=True, default=repr)
    return {"resolved": hashlib.sha256(text.encode()).hexdigest()[:12]}


@register_method("joint", description="joint demosaick + rectify by graph Laplacian regularisation (Lan 2020)",
                 reference="Lan, MSc thesis, York University 2020, Algorithm 1", denoises=True,
                 extra_parameters=tuple(f.name for f in fields(JointConfig)), check_options=check_joint_options,
                 api_only=("trace", "reference"), cite=joint_citations, describe=describe_joint,
                 warm_up="jdr.methods.lan2020:warm_joint")
def joint(bayer, map_x, map_y, *, pattern, sigma=None, config="auto", trace=None, reference=None, backend="auto",
          noise=None, vst=True, **overrides):
    """``jdr.rectify(..., method="joint")``: :func:`joint_rectify` returning the image.

    ``config`` is ``"auto"`` (noise-aware, the default), ``"guided"`` (graph from a
    non-local-means pilot), ``"local"``, ``"thesis"`` or ``"thesis_literal"``; any
    field of :class:`JointConfig` given as a keyword overrides it (``patch_size=0``
    means no patches). Pass a list as ``trace`` to receive the per-iteration
    records (with PSNR/SSIM when ``reference`` is given). ``config="pnp"`` names
    another method, ``pnp`` (:mod:`jdr.methods.venkatakrishnan2013`): its options
    are then the ``pnp`` method's.

    On raw Poisson-Gaussian noise (``noise``), with ``vst`` the solver runs in the
    variance-stabilised domain (:func:`jdr.methods._vst.stabilised`); without, at the
    equivalent ``sigma`` (the Gaussian level of the same mean variance).
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(joint, bayer, map_x, map_y, pattern=pattern, noise=noise, config=config, trace=trace,
                          reference=reference, backend=backend, **overrides)
    from ._glr_kernels import announce_compile, use_numba

    if use_numba(backend):
        announce_compile()
    result = joint_rectify(bayer, map_x, map_y, pattern=pattern, sigma=sigma, config=config, reference=reference,
                           backend=backend, **_patch_overrides(overrides))
    if trace is not None:
        trace.extend(result.trace)
    return result.image


def warm_joint() -> None:
    """Compile (or load from numba's cache) the kernels of the default solver: a 32 x 32 frame through it.

    ``jdr bench`` calls it in each worker before timing a ``joint`` row, so no row's
    ``seconds`` holds a compilation.
    """
    from ._glr_kernels import HAVE_NUMBA
    from .baselines import load_demosaickers

    load_demosaickers()  # the data terms and pilots that demosaick with colour-demosaicing
    if not HAVE_NUMBA:
        return
    y, x = np.mgrid[0:32, 0:32].astype(np.float32)
    bayer = (0.5 + 0.25 * np.sin(x / 3.0) * np.cos(y / 4.0)).astype(np.float32)
    joint(bayer, x * 0.9 + 1.5, y * 0.9 + 1.5, pattern="RGGB", sigma=5.0)
