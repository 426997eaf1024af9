"""Training samples from any jdr dataset folder: aligned patches of the pinhole view and the Bayer fisheye.

A sample is what a network for joint demosaicking and rectification learns from
(:class:`Sample`): a ``P x P`` patch of the pinhole view (the target), the window
of the fisheye mosaic that its map reads (noisy, CFA phase kept: the window starts
at even coordinates, so its pattern is the mosaic's), the patch's map as
coordinates into that window, the valid mask, and the noise it was given.

:class:`Patches` is a map-style dataset over a folder in the York layout
(:class:`jdr.datasets.PairedDataset`: rendered, warped, the York set): sample
``i`` of epoch ``e`` is drawn from ``(seed, e, i)`` alone, so it is the same in
every run and whatever process computes it. Give it to a PyTorch ``DataLoader``
as it is (a DataLoader takes any object with ``__len__`` and ``__getitem__``):
its workers get disjoint indices from the sampler, the ranks of a distributed
run theirs from ``torch.utils.data.DistributedSampler``, and :func:`collate`
stacks a batch, padding windows of different sizes. Without PyTorch, index it
or iterate it: nothing here imports torch until :func:`collate` is asked for
tensors.

A dataset whose pairs have maps of their own (``jdr render --lens-random``: each view
its own lens, ``<scene>/maps/NNNN.h5``) gives each sample its pair's map, and the patch
origins worth sampling are found per pair.

Noise is drawn with the sample: white Gaussian noise on the sRGB mosaic at a sigma
drawn from ``sigmas`` (the thesis's protocol), or with ``noises`` the raw
protocol's Poisson-Gaussian noise on the camera's raw mosaic of the linear renders
(:func:`jdr.noise.poisson_gaussian`, :data:`jdr.isp.DEFAULT_CAMERA`), whose target
is then the linear pinhole view through the same camera's ISP.

References
----------
- ``lan2020thesis``: F. Lan, MSc thesis, York University, 2020: the pairs, the map and the sRGB protocol.
- ``brooks2019unprocessing``: T. Brooks et al., "Unprocessing images for learned raw denoising", CVPR 2019:
  the raw protocol's camera.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cfa import check_pattern, mosaic
from ..datasets import PairedDataset
from ..errors import JdrInputError
from ..files import read_image
from ..noise import awgn, parse_noise, poisson_gaussian

__all__ = ["Sample", "FisheyePatch", "Patches", "collate", "collate_numpy"]

#: Sensor pixels kept around the mapped points of a patch: the bilinear footprint (1 px) and a
#: demosaicker's support (Malvar's 5 x 5 kernels: 2 px), rounded up.
MARGIN = 4


@dataclass
class Sample:
    """One training sample (see the module docstring).

    Attributes
    ----------
    target : ndarray
        ``P x P x 3`` float32 in [0, 1]: the pinhole patch (sRGB; the raw protocol's ISP output with ``noises``).
    bayer : ndarray
        ``h x w`` float32 noisy mosaic window of the fisheye, ``h`` and ``w`` even.
    clean : ndarray
        ``h x w x 3`` float32: the noise-free fisheye window (sRGB, or the camera's raw RGB with ``noises``).
    map_x, map_y : ndarray
        ``P x P`` float32: the patch's reverse map, in the window's pixel coordinates.
    mask : ndarray
        ``P x P`` bool: the patch pixels whose map lands inside the image circle and the window.
    pattern : str
        The window's Bayer pattern (the mosaic's: the window starts at even coordinates).
    sigma : float
        The white-noise sigma in 8-bit units (for raw noise, that of the same mean variance).
    noise : str
        The raw noise spec, or "" for white noise.
    scene, frame : str
        The pair the sample comes from.
    origin : tuple of int
        ``(row, column)`` of the patch in the pinhole view.
    window : tuple of int
        ``(row, column)`` of the window in the fisheye image.
    """

    target: np.ndarray
    bayer: np.ndarray
    clean: np.ndarray
    map_x: np.ndarray
    map_y: np.ndarray
    mask: np.ndarray
    pattern: str
    sigma: float
    noise: str
    scene: str
    frame: str
    origin: tuple[int, int]
    window: tuple[int, int]


@dataclass
class FisheyePatch:
    """A square patch of the fisheye view alone, for a denoiser of the sensor domain (:meth:`Patches.fisheye_patch`).

    Attributes
    ----------
    bayer : ndarray
        ``S x S`` float32 noisy mosaic (the patch starts at even coordinates: the mosaic's pattern).
    clean : ndarray
        ``S x S x 3`` float32: the noise-free fisheye patch.
    pattern : str
    sigma : float
        The white-noise sigma in 8-bit units.
    scene, frame : str
    origin : tuple of int
        ``(row, column)`` of the patch in the fisheye image.
    """

    bayer: np.ndarray
    clean: np.ndarray
    pattern: str
    sigma: float
    scene: str
    frame: str
    origin: tuple[int, int]


@dataclass
class _Geometry:
    """A map's geometry: the map, its mask and the patch origins worth sampling (shared, or one pair's)."""

    map_x: np.ndarray
    map_y: np.ndarray
    mask: np.ndarray
    origins: np.ndarray = field(repr=False)


class Patches:
    """Aligned training samples of a jdr dataset folder, ``patches`` of them an epoch.

    Parameters
    ----------
    root : path-like
        A dataset in the York layout (``jdr render``, ``jdr warp``, York).
    patch : int
        The target patch's side ``P`` in pinhole pixels (even).
    patches : int, optional
        Samples an epoch; default 16 per pair.
    seed : int
        The stream's seed: sample ``i`` of epoch ``e`` depends on ``(seed, e, i)`` only.
    sigmas : tuple of float
        White noise: sigma drawn uniformly in ``[low, high]`` (8-bit units); ``(s, s)`` for one level.
    noises : tuple of str
        Raw Poisson-Gaussian noise instead (profiles or ``pg:...`` specs of :func:`jdr.noise.parse_noise`),
        one drawn per sample; needs the dataset's linear renders.
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        The mosaic's pattern.
    min_valid : float
        The least share of a patch's pixels whose map lands in the image circle.
    map_kind : {"calibrated", "analytic"}, optional
        Which map of a rendered dataset's ``calibration.h5`` (default: calibrated).
    cache : int
        Pairs kept decoded in each process.

    Raises
    ------
    JdrInputError
        A folder that is no dataset, a patch larger than the view or odd, no patch with enough valid
        pixels, bad sigmas or noise specs, raw noise without linear renders.
    """

    def __init__(self, root: str | os.PathLike, *, patch: int = 128, patches: int | None = None, seed: int = 0,
                 sigmas: tuple[float, float] = (0.0, 20.0), noises: tuple[str, ...] = (), pattern: str = "RGGB",
                 min_valid: float = 0.5, map_kind: str | None = None, cache: int = 8):
        self.data = _open(root, map_kind)
        self.pairs = [(scene, frame) for scene in self.data.scenes for frame in self.data.frames(scene)]
        if not self.pairs:
            raise JdrInputError(f"{root}: no fisheye/perspective pairs")
        self.patch, self.seed, self.pattern = _check_patch(patch, self.data.map.shape, root), int(seed), \
            check_pattern(pattern)
        self.sigmas = _check_sigmas(sigmas)
        self.noises = tuple(parse_noise(n).spec for n in noises)
        if self.noises:
            self.data.linear_paths(*self.pairs[0])  # raw noise needs the linear renders: refused here if missing
        if not 0.0 < float(min_valid) <= 1.0:
            raise JdrInputError(f"min_valid must be in (0, 1], got {min_valid}")
        self.length = 16 * len(self.pairs) if patches is None else int(patches)
        if self.length < 1:
            raise JdrInputError(f"patches must be >= 1, got {patches}")
        self.epoch = 0
        self.min_valid = float(min_valid)
        self._shared = None  # the geometry all pairs share; None where each pair has its own map
        if not self.data.per_pair_maps:
            scene, frame = self.pairs[0]
            sensor = read_image(self.data.paths(scene, frame)[0]).shape[:2]
            self._shared = _geometry(self.data.map, sensor, self.patch, self.min_valid, root)
        self._cache_size = max(1, int(cache))
        self._cache: OrderedDict = OrderedDict()

    def __len__(self) -> int:
        return self.length

    def set_epoch(self, epoch: int) -> None:
        """Draw the samples of ``epoch`` from now on (as ``DistributedSampler.set_epoch`` does for indices)."""
        self.epoch = int(epoch)

    def __getitem__(self, index: int) -> Sample:
        return self.sample(index, self.epoch)

    def sample(self, index: int, epoch: int) -> Sample:
        """Sample ``index`` of ``epoch``, whatever epoch is set (for a stream that runs over epochs in workers)."""
        if not 0 <= int(index) < self.length:
            raise IndexError(f"sample {index} of {self.length}")
        rng = np.random.default_rng([self.seed, int(epoch), int(index)])
        scene, frame = self.pairs[int(rng.integers(len(self.pairs)))]
        pair, geometry = self._pair(scene, frame)
        flat = int(geometry.origins[rng.integers(len(geometry.origins))])
        oy, ox = divmod(flat, geometry.mask.shape[1])
        return self._sample(rng, pair, geometry, oy, ox, f"{scene}/{frame}|{int(epoch)}|{int(index)}")

    def __iter__(self):
        return (self[i] for i in range(self.length))

    def fisheye_patch(self, index: int, epoch: int, size: int) -> FisheyePatch:
        """An ``size x size`` patch of the fisheye view around the pixels sample ``index`` of ``epoch`` reads.

        The same draw as :meth:`sample` (pair, pinhole patch, sigma), then the fisheye
        square centred on the sensor window that patch reads, moved inside the image and
        to even coordinates: the sensor pixels a rectified view uses, weighted as it uses
        them. White noise only (``sigmas``).
        """
        if not 0 <= int(index) < self.length:
            raise IndexError(f"sample {index} of {self.length}")
        size = _check_patch(size, self.data.map.shape, self.data.root)
        rng = np.random.default_rng([self.seed, int(epoch), int(index)])
        scene, frame = self.pairs[int(rng.integers(len(self.pairs)))]
        pair, g = self._pair(scene, frame)
        flat = int(g.origins[rng.integers(len(g.origins))])
        oy, ox = divmod(flat, g.mask.shape[1])
        rows, cols = slice(oy, oy + self.patch), slice(ox, ox + self.patch)
        valid = g.mask[rows, cols]
        cy, cx = float(np.mean(g.map_y[rows, cols][valid])), float(np.mean(g.map_x[rows, cols][valid]))
        height, width = pair.fisheye.shape[:2]
        if size > min(height, width):
            raise JdrInputError(f"{self.data.root}: a {size} px fisheye patch is larger than the {width} x {height} "
                                f"px fisheye view")
        y0 = int(np.clip(round(cy - size / 2), 0, height - size)) & ~1
        x0 = int(np.clip(round(cx - size / 2), 0, width - size)) & ~1
        clean = np.ascontiguousarray(pair.fisheye[y0:y0 + size, x0:x0 + size], np.float32)
        low, high = self.sigmas
        sigma = float(rng.uniform(low, high)) if high > low else low
        bayer = awgn(mosaic(clean, self.pattern), sigma, self.seed,
                     image_id=f"{scene}/{frame}|{int(epoch)}|{int(index)}|fisheye")
        return FisheyePatch(bayer, clean, self.pattern, sigma, scene, frame, (y0, x0))

    def _pair(self, scene: str, frame: str):
        """The decoded pair and its geometry (the shared one, or that of the pair's own map), cached."""
        key = (scene, frame)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        pair = self.data.load(scene, frame, linear=bool(self.noises))
        if self.noises:
            from ..isp import DEFAULT_CAMERA

            pair.fisheye_linear = DEFAULT_CAMERA.unprocess(pair.fisheye_linear)
            pair.pinhole_linear = DEFAULT_CAMERA.process(np.clip(DEFAULT_CAMERA.unprocess(pair.pinhole_linear),
                                                                 0.0, 1.0))
        geometry = self._shared
        if geometry is None:  # the pair's own map
            geometry = _geometry(pair.map, pair.fisheye.shape[:2], self.patch, self.min_valid,
                                 self.data.map_path_of(scene, frame))
        self._cache[key] = pair, geometry
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return pair, geometry

    def _sample(self, rng, pair, g: _Geometry, oy, ox, image_id) -> Sample:
        p, scene, frame = self.patch, pair.scene, pair.frame
        rows, cols = slice(oy, oy + p), slice(ox, ox + p)
        mx, my, valid = g.map_x[rows, cols], g.map_y[rows, cols], g.mask[rows, cols]
        (y0, y1), (x0, x1) = _window(my[valid], mx[valid], pair.fisheye.shape[:2])
        clean = (pair.fisheye_linear if self.noises else pair.fisheye)[y0:y1, x0:x1]
        target = (pair.pinhole_linear if self.noises else pair.pinhole)[rows, cols]
        local_x, local_y = (mx - x0).astype(np.float32), (my - y0).astype(np.float32)
        inside = valid & (local_x >= 0) & (local_y >= 0) & (local_x <= x1 - x0 - 1) & (local_y <= y1 - y0 - 1)
        raw = mosaic(np.clip(clean, 0.0, None) if self.noises else clean, self.pattern)
        if self.noises:
            spec = self.noises[int(rng.integers(len(self.noises)))]
            bayer = poisson_gaussian(raw, spec, self.seed, image_id=image_id)
            sigma, noise = parse_noise(spec).equivalent_sigma(bayer), spec
        else:
            low, high = self.sigmas
            sigma, noise = float(rng.uniform(low, high)) if high > low else low, ""
            bayer = awgn(raw, sigma, self.seed, image_id=image_id)
        return Sample(np.ascontiguousarray(target, np.float32), bayer, np.ascontiguousarray(clean, np.float32),
                      local_x, local_y, inside, self.pattern, float(sigma), noise, scene, frame, (oy, ox), (y0, x0))


def _open(root, map_kind) -> PairedDataset:
    if not Path(root).is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if Path(root).exists() else 'no such dataset folder'}")
    if map_kind is None and (Path(root) / "calibration.h5").is_file():
        map_kind = "calibrated"
    return PairedDataset(root, map_kind=map_kind)


def _check_patch(patch, shape, root) -> int:
    if isinstance(patch, bool) or not isinstance(patch, (int, np.integer)) or patch < 2 or patch % 2:
        raise JdrInputError(f"patch must be an even number of pixels >= 2, got {patch!r}")
    if patch > min(shape):
        raise JdrInputError(f"{root}: a {patch} px patch is larger than the {shape[1]} x {shape[0]} px view")
    return int(patch)


def _check_sigmas(sigmas) -> tuple[float, float]:
    try:
        low, high = (float(s) for s in sigmas)
    except (TypeError, ValueError):
        raise JdrInputError(f"sigmas must be (low, high) in 8-bit units, got {sigmas!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and 0 <= low <= high):
        raise JdrInputError(f"sigmas must be 0 <= low <= high, finite, got {sigmas!r}")
    return low, high


def _geometry(rmap, sensor: tuple[int, int], patch: int, min_valid: float, where) -> _Geometry:
    """The map, its valid mask on a ``sensor`` of ``(H, W)`` and the patch origins with ``min_valid`` valid pixels.

    The shares come from a summed-area table; ``where`` names the map in the error.
    """
    mask = rmap.mask(sensor)
    table = np.zeros((mask.shape[0] + 1, mask.shape[1] + 1), np.int64)
    table[1:, 1:] = mask.cumsum(0).cumsum(1)
    counts = table[patch:, patch:] - table[:-patch, patch:] - table[patch:, :-patch] + table[:-patch, :-patch]
    good = np.flatnonzero(counts >= min_valid * patch * patch)
    if not good.size:
        raise JdrInputError(f"{where}: no {patch} px patch has {min_valid:.0%} of its pixels inside the image circle")
    oy, ox = np.divmod(good, counts.shape[1])
    return _Geometry(np.asarray(rmap.map_x, np.float32), np.asarray(rmap.map_y, np.float32), mask,
                     (oy * mask.shape[1] + ox).astype(np.int64))


def _window(ys: np.ndarray, xs: np.ndarray, shape: tuple[int, int]) -> tuple[tuple[int, int], tuple[int, int]]:
    """Even-aligned ``(y0, y1), (x0, x1)`` of the sensor pixels the mapped points ``(ys, xs)`` read.

    With :data:`MARGIN` around them, clipped to the image (whose sides are even).
    """
    def span(values, length):
        low = max(0, int(np.floor(values.min())) - MARGIN) & ~1
        high = min(length, int(np.ceil(values.max())) + 1 + MARGIN)
        high = min(length, low + 2 * -(-(high - low) // 2))
        return low, max(high, low + 2)

    return span(ys, shape[0]), span(xs, shape[1])


def collate_numpy(samples: list[Sample]) -> dict:
    """A batch as NumPy arrays: windows zero-padded to the batch's largest (``window_mask`` marks the real part).

    Keys: ``target`` ``(B, P, P, 3)``, ``bayer`` ``(B, h, w)``, ``window_mask`` ``(B, h, w)``,
    ``clean`` ``(B, h, w, 3)``, ``map_x``, ``map_y``, ``mask`` ``(B, P, P)``, ``sigma`` ``(B,)``, and the
    lists ``pattern``, ``noise``, ``scene``, ``frame``.
    """
    if not samples:
        raise JdrInputError("collate: an empty batch")
    h = max(s.bayer.shape[0] for s in samples)
    w = max(s.bayer.shape[1] for s in samples)
    batch = {"bayer": np.zeros((len(samples), h, w), np.float32), "window_mask": np.zeros((len(samples), h, w), bool),
             "clean": np.zeros((len(samples), h, w, 3), np.float32)}
    for k, s in enumerate(samples):
        sh, sw = s.bayer.shape
        batch["bayer"][k, :sh, :sw] = s.bayer
        batch["window_mask"][k, :sh, :sw] = True
        batch["clean"][k, :sh, :sw] = s.clean
    for name in ("target", "map_x", "map_y", "mask"):
        batch[name] = np.stack([getattr(s, name) for s in samples])
    batch["sigma"] = np.array([s.sigma for s in samples], np.float32)
    for name in ("pattern", "noise", "scene", "frame"):
        batch[name] = [getattr(s, name) for s in samples]
    return batch


def collate(samples: list[Sample]) -> dict:
    """:func:`collate_numpy` with the arrays as PyTorch tensors (a ``DataLoader``'s ``collate_fn``)."""
    from ..methods._torch import import_torch

    torch = import_torch()
    return {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in collate_numpy(samples).items()}
