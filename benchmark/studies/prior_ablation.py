"""How far can a graph prior go? Richer graphs for the joint solver, against ``bm3d``.

Issue 12 asks the joint default to beat Malvar + colour BM3D + remap by 0.3 dB
with noise. Its prior is a quadratic form on an 8-neighbour graph from a
non-local-means pilot. This script measures richer priors, each solved with
SciPy's sparse conjugate gradient:

- ``glr_r1``: the default's prior (re-implemented; must equal ``joint``);
- ``glr_r2``: the 20 neighbours with dy^2 + dx^2 <= 6 instead of 8;
- ``glr_knn``: the 8 most similar pixels in an 11 px search window, by 5 x 5 patch
  distance on the pilot: non-local edges, as in the OGLR of Pang and Cheung,
  "Graph Laplacian regularization for image denoising: analysis in the
  continuous domain", IEEE TIP 26(4), 2017;
- ``glr_sensor``: the same graph prior on the sensor grid (Malvar demosaick,
  where the noise is not yet spread by the remap), then a bilinear remap;
- ``glr_sensor_wiener``: ``glr_sensor`` followed by an empirical Wiener filter in
  sliding 8 x 8 DCT blocks with the GLR estimate as the oracle (step 2 of
  Dabov et al., "Image denoising by sparse 3-D transform-domain collaborative
  filtering", IEEE TIP 16(8), 2007, without the block matching);
- ``glr_sensor_bm3d_wiener``: ``glr_sensor`` followed by that step 2 whole: the
  16 blocks most like each reference block (every 3 px, 15 px search, on the
  oracle's luminance) filtered together in a 3-D DCT.

Every variant's parameters were chosen at sigma = 15 **on the frames it runs on**
(York 0006 and 0010 of every scene, the project's tuning frames), so the numbers
are optimistic bounds: a variant below ``bm3d`` here is below it anywhere. Run::

    python -m benchmark.studies.prior_ablation --york ../shared/york --out results/prior_ablation.csv [--sigmas 10,15,20]

It prints mean PSNR / SSIM per variant and sigma and writes one row per image
(temporary file, then renamed). ``bm3d`` needs ``pip install -e '.[bm3d]'`` and
takes about 40 s an image; the rest take 1-6 s each.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pandas as pd
import scipy.fft
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg

import jdr
from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.maps import remap
from jdr.methods import lan2020
from jdr.methods._glr_kernels import edge_slices
from jdr.methods.baselines import demosaick
from jdr.methods.buades2005 import denoise_rgb
from jdr.metrics import psnr, ssim

from ..bench import noisy_mosaic

__all__ = ["VARIANTS", "main"]

TUNING_FRAMES = ("0006", "0010")
OPPONENT = lan2020.OPPONENT.astype(np.float64)      # orthonormal: its inverse is its transpose
#: variant -> (prior options, chosen at sigma = 15 on the tuning frames; grids in the closing note of issue 12)
VARIANTS = {
    "glr_r1": dict(radius=1, k=0.25, mu=2.0),
    "glr_r2": dict(radius=2, k=0.2, mu=0.7),
    "glr_knn": dict(knn=8, k=0.15, mu=4.0),
    "glr_sensor": dict(radius=1, k=0.35, mu=1.0, sensor=True),
    "glr_sensor_wiener": dict(radius=1, k=0.35, mu=1.0, sensor=True, wiener=1.6),
    "glr_sensor_bm3d_wiener": dict(radius=1, k=0.35, mu=1.0, sensor=True, grouped_wiener=2.2),
}


def _offsets(radius):
    """Half of the (dy, dx) with dy^2 + dx^2 <= radius^2 + radius: each undirected edge once."""
    return [(dy, dx) for dy in range(radius + 1) for dx in range(-radius, radius + 1)
            if not (dy == 0 and dx <= 0) and dy * dy + dx * dx <= radius * radius + radius]


def _opponent(rgb):
    """(3, h, w) RGB -> the :data:`jdr.methods.lan2020.OPPONENT` basis of the default's chroma prior."""
    return np.einsum("kc,chw->khw", OPPONENT, rgb)


def _rgb(opponent):
    return np.einsum("kc,khw->chw", OPPONENT, opponent)


def _spans(n, d):
    """Source and target slices of a shift by d along an axis of length n."""
    return slice(max(0, -d), n - max(0, d)), slice(max(0, d), n + min(0, d))


def _laplacian(edges, n):
    """L = D - W of the symmetrised edge list (rows, cols, weights); returns (L, degree)."""
    rows, cols, vals = (np.concatenate(part) for part in zip(*edges))
    weights = sparse.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    weights = weights.maximum(weights.T)
    degree = np.asarray(weights.sum(axis=1)).ravel()
    return sparse.diags(degree) - weights, degree


def local_graph(guide, radius, scale):
    """Edges to every neighbour within ``radius``, ``exp(-|g_i - g_j|^2 / scale^2)`` (3.5), colours averaged."""
    _, h, w = guide.shape
    index = np.arange(h * w).reshape(h, w)
    edges = []
    for dy, dx in _offsets(radius):
        src, dst = edge_slices(h, w, dy, dx)
        diff = ((guide[(slice(None),) + src] - guide[(slice(None),) + dst]) ** 2).mean(axis=0)
        edges.append((index[src].ravel(), index[dst].ravel(), np.exp(-diff / scale**2).ravel()))
    return _laplacian(edges, h * w)


def knn_graph(guide, k_nearest, scale, *, search=5, patch=5):
    """Non-local edges: to the ``k_nearest`` pixels of smallest patch difference.

    The difference is the mean squared ``patch`` x ``patch`` one, within ``(2 search + 1)^2``.
    """
    import cv2

    _, h, w = guide.shape
    index = np.arange(h * w).reshape(h, w)
    offsets = np.array([(dy, dx) for dy in range(-search, search + 1) for dx in range(-search, search + 1)
                        if (dy, dx) != (0, 0)])
    distance = np.full((len(offsets), h, w), np.inf, np.float32)
    for i, (dy, dx) in enumerate(offsets):
        (ys, yt), (xs, xt) = _spans(h, dy), _spans(w, dx)
        diff = np.zeros((h, w), np.float32)
        diff[ys, xs] = ((guide[:, ys, xs] - guide[:, yt, xt]) ** 2).mean(axis=0)
        distance[i, ys, xs] = cv2.boxFilter(diff, -1, (patch, patch), borderType=cv2.BORDER_REFLECT)[ys, xs]
    chosen = np.argpartition(distance, k_nearest, axis=0)[:k_nearest]
    chosen_distance = np.take_along_axis(distance, chosen, axis=0)
    target = (np.arange(h)[None, :, None] + offsets[chosen, 0]) * w + np.arange(w)[None, None, :] + offsets[chosen, 1]
    ok = np.isfinite(chosen_distance)
    source = np.broadcast_to(index, chosen.shape)[ok]
    return _laplacian([(source, target[ok], np.exp(-chosen_distance[ok] / scale**2))], h * w)


def _solve(laplacian, degree, rhs, mu, start, tol):
    """(I + mu L) x = rhs (3.2), Jacobi-preconditioned CG from ``start``."""
    system = sparse.identity(rhs.size, format="csr") + mu * laplacian
    x, _ = sparse_linalg.cg(system, rhs.ravel(), x0=start.ravel(), rtol=tol,
                            M=sparse.diags(1.0 / (1.0 + mu * degree)), maxiter=300)
    return x.reshape(rhs.shape)


def iterated_glr(data, pilot, sigma, *, radius=1, knn=None, k=0.25, mu=2.0, chroma_mu=5.0, iterations=3,
                 refine=1.25, tol=1e-3):
    """The default's iterated GLR (``auto_config``) with another graph: ``data`` and ``pilot`` (3, h, w) RGB."""
    scale = k * max(sigma, 1.0) * np.sqrt(2.0) / 255.0
    observed = _opponent(data)
    x = observed.copy()
    for iteration in range(iterations):
        guide = pilot if iteration == 0 else _rgb(x)
        width = scale * (1.0 if iteration == 0 else refine)
        laplacian, degree = knn_graph(guide, knn, width) if knn else local_graph(guide, radius, width)
        target = observed if iteration == 0 else x
        x = np.stack([_solve(laplacian, degree, target[c], mu * (chroma_mu if c else 1.0), x[c], tol)
                      for c in range(3)])
    return _rgb(x)


def dct_wiener(noisy, oracle, sigma, *, block=8, step=2):
    """Empirical Wiener filter of ``noisy`` (h, w) in sliding DCT blocks every ``step`` px, spectra from ``oracle``.

    :func:`grouped_wiener` with groups of one block.
    """
    return grouped_wiener(noisy[None], oracle[None], [sigma], block=block, stride=step, search=0, group=1)[0]


def grouped_wiener(noisy, oracle, sigma, *, block=8, stride=3, search=7, group=16):
    """Step 2 of BM3D (Dabov et al. 2007) with ``oracle`` as the basic estimate.

    For reference blocks every ``stride`` px, the ``group`` blocks
    of least squared difference from it in the oracle's first channel within +-``search`` px; each group's 3-D DCT
    Wiener-filtered with the oracle's spectrum; blocks aggregated with the inverse of their residual noise energy.
    ``noisy`` and ``oracle``: (C, h, w) in a decorrelated colour basis, ``sigma``: the noise of each channel.
    """
    import cv2

    channels, h, w = noisy.shape
    guide = np.ascontiguousarray(oracle[0], np.float32)
    ny, nx = h - block + 1, w - block + 1                                   # block top-left corners
    ry = np.unique(np.r_[np.arange(0, ny, stride), ny - 1])
    rx = np.unique(np.r_[np.arange(0, nx, stride), nx - 1])
    offsets = np.array([(dy, dx) for dy in range(-search, search + 1) for dx in range(-search, search + 1)])
    distance = np.empty((len(offsets), len(ry), len(rx)), np.float32)
    for i, (dy, dx) in enumerate(offsets):
        (ys, yt), (xs, xt) = _spans(h, dy), _spans(w, dx)
        diff = np.full((h, w), 1e3, np.float32)                             # outside the image: never chosen
        diff[ys, xs] = (guide[ys, xs] - guide[yt, xt]) ** 2
        ssd = cv2.boxFilter(diff, -1, (block, block), normalize=False, anchor=(0, 0),
                            borderType=cv2.BORDER_CONSTANT)[np.ix_(ry, rx)]
        inside = ((ry[:, None] + dy >= 0) & (ry[:, None] + dy < ny)) & ((rx[None, :] + dx >= 0) & (rx[None, :] + dx < nx))
        distance[i] = np.where(inside, ssd, np.inf)
    chosen = np.argpartition(distance, group - 1, axis=0)[:group].reshape(group, -1).T          # (G, group)
    corner_y = np.repeat(ry, len(rx))[:, None] + offsets[chosen, 0]
    corner_x = np.tile(rx, len(ry))[:, None] + offsets[chosen, 1]
    rows, cols = np.mgrid[:block, :block]
    pixels = (corner_y[:, :, None, None] + rows) * w + corner_x[:, :, None, None] + cols       # (G, group, b, b)
    flat = pixels.ravel()
    out = np.empty((channels, h * w))
    for c in range(channels):
        spectrum = scipy.fft.dctn(noisy[c].ravel()[pixels], axes=(1, 2, 3), norm="ortho")
        prior = scipy.fft.dctn(oracle[c].ravel()[pixels], axes=(1, 2, 3), norm="ortho") ** 2
        gain = prior / (prior + sigma[c] ** 2)
        estimate = scipy.fft.idctn(spectrum * gain, axes=(1, 2, 3), norm="ortho")
        weight = 1.0 / (sigma[c] ** 2 * (gain**2).sum(axis=(1, 2, 3)) + 1e-12)
        total = np.bincount(flat, np.broadcast_to(weight[:, None, None, None], pixels.shape).ravel(), h * w)
        summed = np.bincount(flat, (estimate * weight[:, None, None, None]).ravel(), h * w)
        out[c] = np.where(total > 0, summed / np.maximum(total, 1e-300), noisy[c].ravel())
    return out.reshape(channels, h, w)


def _sensor_box(map_x, map_y, shape, pad=8):
    """The part of the sensor that the map reads, with a margin."""
    y0, y1 = int(np.floor(np.nanmin(map_y))) - pad, int(np.ceil(np.nanmax(map_y))) + pad + 1
    x0, x1 = int(np.floor(np.nanmin(map_x))) - pad, int(np.ceil(np.nanmax(map_x))) + pad + 1
    return slice(max(y0, 0), min(y1, shape[0])), slice(max(x0, 0), min(x1, shape[1]))


def run_variant(name, bayer, map_x, map_y, sigma, *, pattern="RGGB", search_window=11):
    """One variant's rectified ``h x w x 3`` image in [0, 1]."""
    if name in ("joint", "bm3d"):
        return jdr.rectify(bayer, map_x, map_y, method=name, pattern=pattern, sigma=sigma)
    options = dict(VARIANTS[name])
    sensor, wiener, grouped = (options.pop(key, None) for key in ("sensor", "wiener", "grouped_wiener"))
    malvar = demosaick(bayer, pattern, algorithm="malvar2004")
    denoised = denoise_rgb(malvar, sigma, search_window=search_window)           # the default's pilot
    if not sensor:
        data = lan2020._data_term(bayer, map_x, map_y, pattern, "menon2007" if sigma <= 7.5 else "hql",
                                  malvar=malvar).astype(np.float64)
        pilot = np.moveaxis(remap(denoised, map_x, map_y), -1, 0).astype(np.float64)
        return np.clip(np.moveaxis(iterated_glr(data, pilot, sigma, **options), 0, -1), 0, 1)
    box = _sensor_box(map_x, map_y, bayer.shape)
    data = np.moveaxis(malvar[box], -1, 0).astype(np.float64)
    estimate = iterated_glr(data, np.moveaxis(denoised[box], -1, 0).astype(np.float64), sigma, **options)
    if wiener or grouped:  # block matching only for grouped; plain sliding blocks every 2 px otherwise
        grouping = {} if grouped else dict(stride=2, search=0, group=1)
        estimate = _rgb(grouped_wiener(_opponent(data), _opponent(estimate),
                                       np.full(3, (grouped or wiener) * sigma / 255.0), **grouping))
    image = np.array(malvar, np.float32)
    image[box] = np.moveaxis(estimate, 0, -1)
    return np.clip(remap(image, map_x, map_y), 0, 1)


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--york", required=True, help="York dataset folder")
    parser.add_argument("--out", required=True, help="CSV to write (one row per image, variant and sigma)")
    parser.add_argument("--sigmas", default="10,15,20")
    parser.add_argument("--variants", default="joint,bm3d," + ",".join(VARIANTS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        sigmas = [float(s) for s in args.sigmas.split(",")]
        names = args.variants.split(",")
        unknown = [n for n in names if n not in VARIANTS and n not in ("joint", "bm3d")]
        if unknown:
            raise JdrInputError(f"--variants: unknown {', '.join(unknown)} (known: joint, bm3d, {', '.join(VARIANTS)})")
        if "bm3d" in names and "bm3d" not in jdr.methods():
            raise JdrInputError("--variants: bm3d is not installed (pip install -e '.[bm3d]')")
        data = PairedDataset(args.york)
    except (JdrInputError, ValueError, OSError) as exc:
        print(f"prior_ablation: {exc}", file=sys.stderr)
        return 2
    rows = []
    for scene in data.scenes:
        for frame in TUNING_FRAMES:
            pair = data.load(scene, frame)
            mask, truth = pair.map.mask(), pair.pinhole
            for sigma in sigmas:
                bayer = noisy_mosaic(pair, sigma, args.seed, "RGGB")
                for name in names:
                    start = time.perf_counter()
                    out = run_variant(name, bayer.copy(), pair.map.map_x, pair.map.map_y, sigma)
                    seconds = time.perf_counter() - start
                    if not np.isfinite(out).all():
                        raise RuntimeError(f"{name}: non-finite output on {scene}/{frame} at sigma {sigma:g}")
                    rows.append(dict(scene=scene, frame=frame, sigma=sigma, variant=name, psnr=psnr(truth, out, mask),
                                     ssim=ssim(truth, out, mask), seconds=seconds))
                    print(f"{scene}/{frame} sigma {sigma:g} {name}: {rows[-1]['psnr']:.3f} dB {seconds:.1f} s",
                          flush=True)
    table = pd.DataFrame(rows)
    from benchmark.studies._study import write_rows

    write_rows(args.out, table, float_format="%.4f")
    summary = table.groupby(["sigma", "variant"], sort=False).agg(
        psnr=("psnr", "mean"), ssim=("ssim", "mean"), seconds=("seconds", "median"))
    print("mean PSNR / SSIM, median seconds, York tuning frames", ", ".join(TUNING_FRAMES))
    print(summary.round(4).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
