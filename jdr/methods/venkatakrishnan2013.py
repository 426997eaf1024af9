"""The joint problem with a plug-in denoiser as its prior: the ``pnp`` method.

The thesis reconstructs the rectified image directly from the Bayer samples with
a graph Laplacian prior (3.1)-(3.2). Whether that *joint* formulation beats
demosaick-then-rectify can only be told with the same prior on both sides, so
here the prior is a denoiser ``D`` that the separate pipelines use too
(``nlm``, ``bm3d``, ``ffdnet``: Malvar -> D -> remap). ``pnp[prior=D, ...]`` is
also reached as ``joint[config=pnp, prior=D, ...]``, the name of its rows in the
committed results (an alias: the same rows). Two formulations:

``formulation="direct"``
    ``x = D(H y)``: the thesis's data term ``H_c y`` (one bilinear interpolation of
    each colour's Bayer samples at the mapped points, (3.1)), then ``D`` told the
    noise of ``H_c y``. ``H`` is linear and the samples' noise independent, so the
    per-pixel noise std of ``H_c y`` is exact (:func:`data_term_std`): it varies
    across the frame, between half and all of the samples' std, with the sub-pixel
    position of each mapped point. ``noise_level="map"`` gives that map to FFDNet;
    ``"scalar"`` gives every prior its RMS over the image.

``formulation="forward"``
    ``min_x ||y - S W x||^2 / (2 sigma^2) + R(x)``: ``W`` resamples the rectified
    image onto the fisheye sensor and ``S`` keeps each sensor pixel's colour. ``W``
    is the normalised transpose of the bilinear sampling the map defines (each
    sensor pixel the weighted mean of the rectified pixels that map near it; the
    rectified image up-samples the sensor, most in the periphery, so ``W``
    averages there). Solved by plug-and-play splitting (``venkatakrishnan2013``) with ``D`` as the
    proximal step of ``R`` and the data step by conjugate gradients, one colour at
    a time (a sensor pixel sees one colour). ``splitting="admm"`` is their ADMM at
    a fixed denoiser level (for a denoiser that is a proximal operator it
    converges to the minimiser); ``splitting="hqs"`` the half-quadratic splitting
    with the annealed level of DPIR (``zhang2021dpir``): ``sigma_k`` log-spaced from
    ``sigma_start`` down to the noise, and ``alpha_k = lam * sigma^2 / sigma_k^2``.

The options' values were chosen on York frames 0006 and 0010 only; the figures
and the command are in ``docs/guide/joint.md`` ("Tuning record").

References
----------
- ``venkatakrishnan2013``: S. V. Venkatakrishnan, C. A. Bouman, B. Wohlberg,
  "Plug-and-play priors for model based reconstruction", IEEE GlobalSIP 2013.
- ``zhang2021dpir``: K. Zhang, Y. Li, W. Zuo, L. Zhang, L. Van Gool, R. Timofte,
  "Plug-and-play image restoration with deep denoiser prior", IEEE TPAMI 44(10), 2022.
- ``lan2020thesis``: F. Lan, "Joint demosaicking / rectification of fisheye camera
  images using multi-color graph Laplacian regularization", MSc thesis, York
  University, 2020, (3.1).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..cfa import check_pattern, pattern_tile
from ..errors import JdrInputError
from ..noise import estimate_noise_sigma
from . import lan2020 as _joint  # noqa: F401  (joint must be registered before pnp names its alias)
from ._options import check_run_options, is_real_number
from ._registry import register_alias, register_method

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["PnPConfig", "PRIORS", "FORMULATIONS", "SPLITTINGS", "PNP_FIELDS", "pnp", "pnp_rectify",
           "data_term_std", "prior_input", "sensor_operator", "check_pnp_options", "pnp_citations", "describe_pnp"]

PRIORS = ("nlm", "bm3d", "ffdnet")
FORMULATIONS = ("direct", "forward")
SPLITTINGS = ("hqs", "admm")
NOISE_LEVELS = ("scalar", "map")
STARTS = ("data", "separate")
WEIGHTS_OPTIONS = ("published", "jdr")


@dataclass(frozen=True)
class PnPConfig:
    """Options of the ``pnp`` method (see the module docstring).

    Attributes
    ----------
    prior : {"nlm", "bm3d", "ffdnet"}
        The denoiser ``D``; in the Python API also a callable ``D(image, level)``
        (``image`` ``h x w x 3``, ``level`` the noise std in [0, 1] units, a number
        or an ``h x w x 3`` map).
    formulation : {"direct", "forward"}
        ``D(H y)``, or the forward model solved by splitting.
    noise_factor : float
        ``D`` is told ``noise_factor`` times the noise std it is given.
    noise_level : {"scalar", "map"}
        ``direct``: the RMS of the exact std map, or the map itself (FFDNet only).
    splitting : {"hqs", "admm"}
        ``forward``: DPIR's annealed half-quadratic splitting, or ADMM.
    iterations : int
        ``forward``: splitting iterations.
    sigma_start : float
        ``hqs``: the first denoiser level (8-bit units; DPIR starts at 49 from ``H y``).
        One iteration runs at the noise's level.
    lam : float
        ``hqs``: DPIR's lambda, ``alpha_k = lam sigma^2 / sigma_k^2`` (the weight of the
        data against the prior; DPIR's own is 0.23).
    rho_level : float
        ``admm``: the fixed denoiser level as a multiple of the noise sigma.
    cg_iterations : int
        Conjugate-gradient steps of each data step (warm-started).
    sigma_floor : float
        The noise level (8-bit units) assumed below it, so that a noise-free
        mosaic still has a well-posed data step.
    start : {"separate", "data"}
        ``forward``: the first iterate, the separate pipeline with the same prior
        (Malvar -> D -> remap: the registered method ``prior``; a callable prior needs
        ``"data"``), or ``H y`` (3.1).
    weights : {"published", "jdr"}
        ``prior=ffdnet``: the published colour model, or jdr's fine-tune as this prior
        (trained on :func:`prior_input`: ``H_c y`` told its exact std; its card
        ``jdr/learn/weights/ffdnet_prior.json``), whose separate start is ``ffdnet[weights=jdr]``.
        The fine-tune runs at ``sigma = 0`` too.
    """

    prior: str | Callable = "ffdnet"
    formulation: str = "forward"
    noise_factor: float = 1.0
    noise_level: str = "scalar"
    splitting: str = "hqs"
    iterations: int = 3
    sigma_start: float = 30.0
    lam: float = 0.1
    rho_level: float = 1.0
    cg_iterations: int = 10
    sigma_floor: float = 0.5
    start: str = "separate"
    weights: str = "published"

    def validate(self) -> "PnPConfig":
        """The configuration itself, once every value is checked (:class:`JdrInputError` for one out of range)."""
        if not (callable(self.prior) or self.prior in PRIORS):
            raise JdrInputError(f"pnp: prior must be one of {', '.join(PRIORS)}, got "
                                f"{self.prior!r}")
        for name, allowed in (("formulation", FORMULATIONS), ("splitting", SPLITTINGS),
                              ("noise_level", NOISE_LEVELS), ("start", STARTS)):
            if getattr(self, name) not in allowed:
                raise JdrInputError(f"pnp: {name} must be one of {', '.join(allowed)}, got "
                                    f"{getattr(self, name)!r}")
        if self.weights not in WEIGHTS_OPTIONS:
            raise JdrInputError(f"pnp: weights must be one of {', '.join(WEIGHTS_OPTIONS)}, got {self.weights!r}")
        if self.weights != "published" and self.prior != "ffdnet":
            raise JdrInputError("pnp: weights=jdr needs prior=ffdnet (the only prior jdr has trained)")
        if self.noise_level == "map" and self.prior != "ffdnet":
            raise JdrInputError("pnp: noise_level=map needs prior=ffdnet (the only one that takes a noise map)")
        for name in ("noise_factor", "sigma_start", "lam", "rho_level", "sigma_floor"):
            value = getattr(self, name)
            if not (is_real_number(value) and np.isfinite(value) and value > 0):
                raise JdrInputError(f"pnp: {name} must be a finite number > 0, got {value!r}")
        if self.formulation == "forward" and self.start == "separate" and callable(self.prior):
            raise JdrInputError("pnp: start=separate needs a named prior (nlm, bm3d, ffdnet); pass start=data")
        for name in ("iterations", "cg_iterations"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise JdrInputError(f"pnp: {name} must be an integer >= 1, got {value!r}")
        return self


PNP_FIELDS = tuple(f.name for f in fields(PnPConfig))


def check_pnp_options(params: dict) -> PnPConfig:
    """The validated :class:`PnPConfig` of ``pnp`` options (refused before any work)."""
    params = check_run_options(params, "pnp", run_options=("vst", "device", "trace", "reference"))
    unknown = sorted(set(params) - set(PNP_FIELDS))
    if unknown:
        raise JdrInputError(f"pnp: no parameter {', '.join(unknown)} (its parameters: {', '.join(PNP_FIELDS)})")
    config = replace(PnPConfig(), **params).validate()
    idle = [name for name in params if name not in _used_fields(config)]
    if idle:
        raise JdrInputError(f"pnp: {', '.join(idle)} {'has' if len(idle) == 1 else 'have'} no effect with "
                            f"formulation={config.formulation}"
                            + (f", splitting={config.splitting}" if config.formulation == "forward" else "")
                            + "; leave {} out".format("it" if len(idle) == 1 else "them"))
    if config.prior == "bm3d":
        from .dabov2007 import HAVE_BM3D

        if not HAVE_BM3D:
            raise JdrInputError("pnp: prior=bm3d needs the bm3d package: pip install -e '.[bm3d]' "
                                "(non-commercial licence)")
    if config.prior == "ffdnet":
        from . import _torch
        from .zhang2018 import WEIGHTS, weight_file

        missing = _torch.missing(WEIGHTS)
        if missing:
            raise JdrInputError(f"pnp: prior=ffdnet {missing}")
        if config.weights == "jdr":
            for name in ("jdr_prior",) + (("jdr",) if config.start == "separate" else ()):
                _torch.weight_path(weight_file(name))
    return config


def _used_fields(config: PnPConfig) -> set[str]:
    """The :class:`PnPConfig` fields that ``config``'s formulation and splitting read."""
    used = {"prior", "formulation", "noise_factor", "sigma_floor", "weights"}
    if config.formulation == "direct":
        return used | {"noise_level"}
    used |= {"splitting", "iterations", "cg_iterations", "start"}
    return used | ({"sigma_start", "lam"} if config.splitting == "hqs" else {"rho_level"})


def pnp_citations(params: dict) -> tuple[str, ...]:
    """The works a ``pnp`` run rests on: the thesis's data term, the splitting, and the prior's papers."""
    prior = params.get("prior", PnPConfig.prior)
    keys = ["lan2020thesis", "venkatakrishnan2013", "zhang2021dpir"]
    keys += {"nlm": ["buades2005", "bradski2000opencv"], "bm3d": ["dabov2007"],
             "ffdnet": ["zhang2018ffdnet", "kair_ffdnet_weights", "paszke2019pytorch"]}.get(prior, [])
    if params.get("weights", "published") == "jdr":
        keys += ["jdr_ffdnet_prior", "jdr_ffdnet_separate"]
    return tuple(keys)


def describe_pnp(params: dict) -> dict:
    """``{"resolved": fields}``: the :class:`PnPConfig` a ``pnp`` spec resolves to, for a row's record."""
    config = check_pnp_options(params)
    resolved = {k: v for k, v in asdict(config).items() if not callable(v)}
    if resolved["weights"] == "published":
        del resolved["weights"]  # as jdr 0.2 recorded its rows, before the option
    else:
        from .zhang2018 import weight_file

        resolved["weights_sha256"] = ",".join(weight_file(n).sha256[:12] for n in ("jdr_prior", "jdr"))
    return {"resolved": resolved}


# --------------------------------------------------------------------------------------------
# The data term and its noise
# --------------------------------------------------------------------------------------------

def data_term_std(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, pattern: str,
                  sigma: float) -> np.ndarray:
    """The exact per-pixel noise std of ``H_c y`` (3.1), ``(3, h, w)`` in [0, 1] units.

    Each sample's noise is Gaussian of ``sigma`` (8-bit units) clipped to [0, 1] at its
    true level (estimated by a 5 x 5 mean of its sub-image,
    :func:`jdr.methods.zhang2018.sample_noise_variance`); ``H_c`` is linear in independent
    samples, so ``var(H_c y)(p) = sum_q w_pq^2 var(q)``: the same interpolation with
    squared weights (:func:`jdr.methods.lan2020.interpolate_same_colour`, ``power=2``).
    Exact except at the sensor's border, where clamped G sites can repeat a sample.
    """
    from ._same_colour import interpolate_same_colour
    from .zhang2018 import sample_noise_variance

    variance = sample_noise_variance(bayer, sigma)
    return np.sqrt(np.maximum(interpolate_same_colour(variance, map_x, map_y, pattern, power=2), 0.0))


def prior_input(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, pattern: str, sigma: float, *,
                floor: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """What the prior of ``formulation="direct"`` is given: ``H_c y`` (3.1) and FFDNet's level map of its std.

    Returns the ``h x w x 3`` float32 data term and the ``ceil(h / 2) x ceil(w / 2)`` half-resolution
    RMS of its exact per-pixel std (:func:`data_term_std` at ``max(sigma, floor)``, [0, 1] units):
    the input ``ffdnet_prior`` (``noise_level="map"``, ``noise_factor=1``) hands FFDNet, and what
    ``benchmark.train --model ffdnet_prior`` trains it on.
    """
    from ._same_colour import interpolate_same_colour
    from .zhang2018 import _half_resolution_level

    image = np.ascontiguousarray(np.moveaxis(interpolate_same_colour(bayer, map_x, map_y, pattern), 0, -1))
    std = np.moveaxis(data_term_std(bayer, map_x, map_y, pattern, max(float(sigma), floor)), 0, -1)
    h, w = image.shape[:2]
    if h % 2 or w % 2:  # as FFDNet pads the image, by replication
        std = np.pad(std, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return image, np.asarray(_half_resolution_level(std), np.float32)


def sensor_operator(map_x: np.ndarray, map_y: np.ndarray, sensor_shape: tuple[int, int],
                    pattern: str) -> list[tuple["sp.csr_matrix", np.ndarray]]:
    """``S_c W`` for c = R, G, B.

    Per colour, the sparse matrix from the rectified image (``h * w`` values) to that colour's sensor pixels that
    see it, and those pixels' flat indices.

    ``W = diag(1 / B^T 1) B^T`` with ``B`` the bilinear sampling of the sensor at the
    mapped points (rectified pixels mapped off the sensor take no part); sensor
    pixels no rectified pixel maps near are left out (no observation of ``x``).
    """
    import scipy.sparse as sp

    big_h, big_w = sensor_shape
    h, w = np.shape(map_x)
    x = np.asarray(map_x, np.float64).ravel()
    y = np.asarray(map_y, np.float64).ravel()
    inside = np.isfinite(x) & np.isfinite(y) & (x >= 0) & (y >= 0) & (x <= big_w - 1) & (y <= big_h - 1)
    p = np.nonzero(inside)[0]
    x, y = x[p], y[p]
    x0 = np.minimum(np.floor(x), big_w - 2).astype(np.int64)
    y0 = np.minimum(np.floor(y), big_h - 2).astype(np.int64)
    fx, fy = x - x0, y - y0
    rows, cols, values = [], [], []
    for dy, dx, weight in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy),
                           (1, 1, fx * fy)):
        rows.append((y0 + dy) * big_w + x0 + dx)
        cols.append(p)
        values.append(weight)
    splat = sp.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(big_h * big_w, h * w))  # B^T; duplicates are summed
    total = np.asarray(splat.sum(axis=1)).ravel()
    tile = pattern_tile(pattern)
    colour = np.tile(tile, ((big_h + 1) // 2, (big_w + 1) // 2))[:big_h, :big_w].ravel()
    operators = []
    for c in range(3):
        seen = np.nonzero((colour == c) & (total > 1e-6))[0]
        operators.append((sp.diags(1.0 / total[seen]) @ splat[seen], seen))
    return operators


# --------------------------------------------------------------------------------------------
# The denoisers
# --------------------------------------------------------------------------------------------

def _denoiser(prior, device: str, weights: str = "published"):
    """``D(image h x w x 3, level)`` with ``level`` the noise std in [0, 1] units (a number or a map)."""
    if callable(prior):
        return prior
    if prior == "ffdnet":
        from .zhang2018 import _half_resolution_level, ffdnet_denoise

        def ffdnet_prior(image, level):
            if np.ndim(level):
                level = _half_resolution_level(np.asarray(level))
            return ffdnet_denoise(image, level, device=device,
                                  weights="published" if weights == "published" else "jdr_prior")
        return ffdnet_prior
    if prior == "bm3d":
        from .dabov2007 import bm3d_denoise

        def bm3d_prior(image, level):
            return bm3d_denoise(image, float(level), label="pnp: prior=bm3d")
        return bm3d_prior
    from .buades2005 import denoise_rgb

    def nlm_prior(image, level):
        # denoise_rgb's h = h_ratio * sigma in 8-bit units; its default ratio 0.7, chosen for nlm
        return denoise_rgb(image, float(level) * 255.0)
    return nlm_prior


def _rms(std: np.ndarray, valid: np.ndarray) -> float:
    return float(np.sqrt(np.mean(std[:, valid] ** 2))) if valid.any() else 0.0


# --------------------------------------------------------------------------------------------
# The solver
# --------------------------------------------------------------------------------------------

def pnp_rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, pattern: str = "RGGB",
                sigma: float, config: PnPConfig | None = None, device: str = "auto",
                trace: list | None = None, reference: np.ndarray | None = None) -> np.ndarray:
    """The rectified image (``h x w x 3``, float32) of the ``pnp`` method (module docstring).

    Parameters
    ----------
    bayer : ndarray
        ``H x W`` mosaic in [0, 1].
    map_x, map_y : ndarray
        The reverse map, rectified ``h x w`` -> sensor coordinates.
    sigma : float
        The mosaic's Gaussian noise std (8-bit units).
    config : PnPConfig
    trace : list, optional
        Receives one record per iteration (``forward``), with PSNR when ``reference``
        (an ``h x w x 3`` image) is given.
    """
    from ..maps import valid_mask
    from ._same_colour import interpolate_same_colour

    pattern = check_pattern(pattern)
    config = (config or PnPConfig()).validate()
    bayer = np.asarray(bayer, np.float32)
    sigma = float(sigma)
    denoise = _denoiser(config.prior, device, config.weights)
    data = interpolate_same_colour(bayer, map_x, map_y, pattern)  # (3, h, w), H_c y
    image = np.ascontiguousarray(np.moveaxis(data, 0, -1))
    if config.formulation == "direct":
        if sigma <= 0 and config.weights == "published":
            return image
        std = data_term_std(bayer, map_x, map_y, pattern, max(sigma, config.sigma_floor))
        valid = valid_mask(map_x, map_y, sensor_shape=bayer.shape, radius=np.inf)
        if config.noise_level == "map":
            level = np.moveaxis(std, 0, -1) * config.noise_factor
        else:
            level = _rms(std, valid) * config.noise_factor
        return np.asarray(denoise(image, level), np.float32)
    if config.start == "separate":
        from ._rectify import rectify

        extra = {"weights": config.weights} if config.weights != "published" else {}
        image = np.asarray(rectify(bayer, map_x, map_y, method=config.prior, pattern=pattern, sigma=sigma, **extra),
                           np.float32)
    return _forward(bayer, map_x, map_y, pattern, max(sigma, config.sigma_floor) / 255.0, config, denoise, image,
                    trace, reference)


def _forward(bayer, map_x, map_y, pattern, noise, config, denoise, start, trace, reference):
    """Plug-and-play splitting of ``min ||y - S W x||^2 / (2 noise^2) + R(x)`` (module docstring)."""
    from scipy.sparse.linalg import LinearOperator, cg

    h, w = np.shape(map_x)
    operators = sensor_operator(map_x, map_y, bayer.shape, pattern)
    flat = bayer.ravel().astype(np.float64)
    observed = [(a, a.T.tocsr(), a.T @ flat[rows]) for a, rows in operators]
    x = start.reshape(h * w, 3).astype(np.float64)
    z, u = x.copy(), np.zeros_like(x)
    if config.splitting == "hqs":
        # one iteration is the last level, the noise's: geomspace's single point would be the first
        levels = np.geomspace(max(config.sigma_start / 255.0, noise), noise, config.iterations) \
            if config.iterations > 1 else np.array([noise])
        alphas = config.lam * noise ** 2 / levels ** 2
    else:
        levels = np.full(config.iterations, config.rho_level * noise)
        alphas = np.full(config.iterations, noise ** 2 / levels[0] ** 2)
    for k, (level, alpha) in enumerate(zip(levels, alphas)):
        target = z - u if config.splitting == "admm" else z
        for c, (a, a_t, a_t_y) in enumerate(observed):
            # (A^T A + alpha I) x = A^T y + alpha target: the data step, warm-started at the current x
            normal = LinearOperator((h * w, h * w), matvec=lambda v, a=a, a_t=a_t, alpha=alpha:
                                              a_t @ (a @ v) + alpha * v, dtype=np.float64)
            x[:, c], _ = cg(normal, a_t_y + alpha * target[:, c], x0=x[:, c], maxiter=config.cg_iterations,
                            rtol=1e-6)
        source = x + u if config.splitting == "admm" else x
        z = np.asarray(denoise(source.reshape(h, w, 3).astype(np.float32), float(level) * config.noise_factor),
                       np.float64).reshape(h * w, 3)
        if config.splitting == "admm":
            u = u + x - z
        if trace is not None:
            record = dict(iteration=k + 1, level=float(level) * 255.0, alpha=float(alpha))
            if reference is not None:
                from ..metrics import psnr

                record["psnr"] = float(psnr(np.clip(z.reshape(h, w, 3), 0, 1), reference))
            trace.append(record)
    return np.asarray(z.reshape(h, w, 3), np.float32)


@register_method("pnp", description="the joint problem with a plug-in denoiser as its prior (plug-and-play, DPIR)",
                 reference="Venkatakrishnan, Bouman, Wohlberg, GlobalSIP 2013; Zhang et al., TPAMI 2022",
                 denoises=True, extra_parameters=PNP_FIELDS, check_options=check_pnp_options,
                 api_only=("trace", "reference"), cite=pnp_citations, describe=describe_pnp,
                 warm_up="jdr.methods._torch:warm_learned")
def pnp(bayer, map_x, map_y, *, pattern, sigma=None, noise=None, vst=True, device="auto", trace=None,
        reference=None, **options):
    """``jdr.rectify(..., method="pnp")``: :func:`pnp_rectify` with the :class:`PnPConfig` of ``options``.

    ``sigma`` (8-bit units) is estimated from the mosaic when omitted
    (:func:`jdr.noise.estimate_noise_sigma`); ``device`` is the learned prior's
    (``auto``: CUDA when present). On raw Poisson-Gaussian noise (``noise``), with
    ``vst`` the solver runs in the variance-stabilised domain
    (:func:`jdr.methods._vst.stabilised`); without, at the equivalent ``sigma``.
    A list as ``trace`` receives one record per iteration (with PSNR against ``reference``).
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(pnp, bayer, map_x, map_y, pattern=pattern, noise=noise, device=device, trace=trace,
                          reference=reference, **options)
    if sigma is None:
        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    return pnp_rectify(bayer, map_x, map_y, pattern=pattern, sigma=sigma, config=check_pnp_options(options),
                       device=device, trace=trace, reference=reference)


# joint[config=pnp, ...] is pnp[...]: the name of the committed results' rows (jdr 0.2), kept as it was.
register_alias("joint", option="config", value="pnp", target="pnp", ignored=("backend",))
