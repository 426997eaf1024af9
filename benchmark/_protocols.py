"""The protocols' inputs, and the computation of one row in a worker.

``srgb``: Gaussian noise on the 8-bit mosaic; ``raw``: Poisson-Gaussian noise on the linear raw mosaic, one
shared ISP; ``photo``: Gaussian noise on the demosaicked fisheye, resampled by a photo pipeline
(:mod:`benchmark._photo`).

Part of ``jdr bench`` (:mod:`benchmark.bench`).
"""

from __future__ import annotations

import functools
import math
import threading
import time
import traceback
from pathlib import Path

import numpy as np

import jdr
from jdr.cfa import mosaic
from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.isp import DEFAULT_CAMERA
from jdr.metrics import ciede2000, cielab, psnr, ring_psnr, ssim
from jdr.noise import awgn, parse_noise, poisson_gaussian

from ._photo import PHOTO, noisy_photo, rectify_photo_spec, warm_photo
from ._results import METRIC_COLUMNS
from ._specs import _open_dataset, _parse_cached


def noisy_mosaic(pair, sigma: float, seed: int, pattern: str) -> np.ndarray:
    """The benchmark's input: the fisheye image mosaicked, with the seeded noise of (seed, scene/frame, sigma)."""
    return awgn(mosaic(pair.fisheye, pattern), sigma, seed, image_id=f"{pair.scene}/{pair.frame}")


def raw_mosaic(pair, noise, seed: int, pattern: str, camera=DEFAULT_CAMERA) -> np.ndarray:
    """The raw protocol's input.

    The linear fisheye in the camera's raw RGB, mosaicked, with the seeded Poisson-Gaussian noise of (seed,
    scene/frame, noise), clipped and quantised.
    """
    linear = camera.unprocess(pair.fisheye_linear)
    return poisson_gaussian(mosaic(linear, pattern), parse_noise(noise), seed, image_id=f"{pair.scene}/{pair.frame}")


def raw_truth(pair, camera=DEFAULT_CAMERA) -> np.ndarray:
    """The raw protocol's ground truth.

    The linear pinhole through the same camera, clipped at black and white as the sensor would, then the shared
    ISP.
    """
    return camera.process(np.clip(camera.unprocess(pair.pinhole_linear), 0.0, 1.0))


def rectify_spec(spec: str, bayer: np.ndarray, rmap, *, pattern: str, sigma: float, noise=None) -> np.ndarray:
    """Run a method spec (name, ``name[options]`` or plugin) as the benchmark does.

    The method gets its own copies of the mosaic and the map (read-only views of
    them, through :func:`jdr.rectify`), so nothing it does reaches another call.
    """
    method = _parse_cached(spec)
    return jdr.rectify(bayer.copy(), rmap.map_x.copy(), rmap.map_y.copy(), method=method.name, pattern=pattern,
                       sigma=sigma, noise=noise, **method.params)


# --- one row (in a worker process) --------------------------------------------------------------------------

_WORKER: dict = {}


def _warm(spec: str) -> None:
    """Compile or load the method's kernels before its first timed row in this worker (``Method.warm_up``)."""
    method = _parse_cached(spec)
    warmed = _WORKER.setdefault("warmed", set())
    if method.name == PHOTO:
        name = f"photo/{method.params['denoise']}"
        if name not in warmed:
            warmed.add(name)
            warm_photo(method.params)
        return
    if method.name not in warmed:
        warmed.add(method.name)
        try:
            entry, _ = jdr.get_method(method.name).routed(method.params)
        except JdrInputError:  # the row itself says what is wrong with it
            return
        entry.warm()


def _init_worker(root: str, york: bool, map_kind: str | None, threads: int) -> None:
    """Process initialiser: share the cores among workers, open the dataset once."""
    import cv2

    cv2.setNumThreads(threads)
    from jdr.methods import _torch

    _torch.set_threads(threads)  # applied when a learned method runs (importing torch here would cost seconds)
    jdr.methods()  # the methods register now, before the worker says ready
    from jdr import _sharma2005  # noqa: F401  (the scores' kernel, loaded here rather than in a first row's timeout)
    try:
        import numba
        import numba.np.ufunc.parallel as numba_parallel

        # Numba guards its thread-pool start with a named semaphore when the start method's name holds
        # "fork" (ours is forkserver); a worker killed on a timeout would leave it behind, and the
        # resource tracker would warn about it at exit. A worker is a leaf process: a thread lock will do.
        if not getattr(numba_parallel, "_backend_init_process_lock", True):
            numba_parallel._backend_init_process_lock = threading.RLock()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass
    _WORKER.clear()
    _WORKER["data"] = _open_dataset(root, york, map_kind)


def _describe_failure(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"the method called sys.exit({exc.code!r})"
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" ({Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _run_row(task: dict, started=None) -> dict:
    """Compute one row; never raises for a method's failure (an exception, ``sys.exit``, a bad result).

    ``started()``, when given, is called as the method begins: the row's ``--timeout`` counts from there,
    not from the reading of its pair and the noise.
    """
    row = dict(task, status="ok", psnr="", ssim="", seconds="", height="", width="", error="")
    try:
        data: PairedDataset = _WORKER["data"]
        raw, photo = task.get("protocol") == "raw", task.get("protocol") == PHOTO
        key = (task["scene"], task["frame"], raw)
        if _WORKER.get("pair_key") != key:
            _WORKER.pop("pair_key", None)
            pair = _WORKER["pair"] = data.load(*key[:2], linear=raw)
            _WORKER["mask"] = pair.map.mask()
            _WORKER["truth"] = raw_truth(pair) if raw else pair.pinhole
            _WORKER["pair_key"] = key
            _WORKER.pop("noisy_key", None)
        pair, mask, truth = _WORKER["pair"], _WORKER["mask"], _WORKER["truth"]
        if _WORKER.get("lab_key") != key:
            _WORKER["truth_lab"] = cielab(truth)
            _WORKER["lab_key"] = key
        row.update(height=pair.map.shape[0], width=pair.map.shape[1])
        noise = parse_noise(task["noise"]) if raw else None
        noisy_key = key + (task["noise"] if raw else float(task["sigma"]), task["seed"], task["pattern"], photo)
        if _WORKER.get("noisy_key") != noisy_key:
            _WORKER.pop("noisy_key", None)
            if raw:
                _WORKER["input"] = raw_mosaic(pair, noise, task["seed"], task["pattern"])
                _WORKER["sigma"] = noise.equivalent_sigma(_WORKER["input"])
            else:
                _WORKER["sigma"] = float(task["sigma"])
                make = noisy_photo if photo else functools.partial(noisy_mosaic, pattern=task["pattern"])
                _WORKER["input"] = make(pair, _WORKER["sigma"], task["seed"])
            _WORKER["noisy_key"] = noisy_key
        sigma = _WORKER["sigma"]
        if raw:
            row["sigma"] = f"{sigma:.4f}"
        _warm(task.get("spec") or task["method"])
        if started is not None:
            started()
        start = time.perf_counter()
        spec = task.get("spec") or task["method"]
        if photo:
            out = rectify_photo_spec(_parse_cached(spec).params, _WORKER["input"].copy(), pair.map, sigma=sigma)
        else:
            out = rectify_spec(spec, _WORKER["input"], pair.map, pattern=task["pattern"], sigma=sigma, noise=noise)
        seconds = time.perf_counter() - start
        if raw:  # the shared ISP: the method's raw RGB to sRGB, as the truth
            out = DEFAULT_CAMERA.process(out)
        scores = psnr(truth, out, mask), ssim(truth, out, mask)
        if not all(math.isfinite(v) for v in scores):
            raise ValueError(f"the scores are not finite (PSNR {scores[0]}, SSIM {scores[1]}): an output identical "
                             "to the truth or an empty mask cannot be ranked")
        colour = ciede2000(truth, out, mask, ref_lab=_WORKER["truth_lab"])
        rings = ring_psnr(truth, out, mask)
        row.update(seconds=f"{seconds:.4f}", psnr=f"{scores[0]:.4f}", ssim=f"{scores[1]:.5f}",
                   ciede2000=f"{colour:.4f}", **{c: _number(v) for c, v in zip(METRIC_COLUMNS[1:], rings)})
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a failing method is a result, not a crash
        row.update(status="failed", psnr="", ssim="", seconds="", error=" ".join(_describe_failure(exc).split())[:500])
    return row


def _number(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else ""


