"""The method registry behind :func:`jdr.rectify`."""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..cfa import check_bayer, check_pattern
from ..errors import JdrInputError
from ..maps import check_map

__all__ = ["Method", "register_method", "methods", "get_method", "rectify"]


@dataclass(frozen=True)
class Method:
    """A registered joint or sequential demosaick/rectify method.

    ``function(bayer, map_x, map_y, *, pattern, sigma, **params)`` takes a float32
    mosaic in [0, 1] and returns an ``H x W x 3`` float image on the map's grid.
    """

    name: str
    function: Callable[..., np.ndarray]
    description: str
    reference: str = ""
    denoises: bool = False
    extra_parameters: tuple[str, ...] = ()

    def parameters(self) -> list[str]:
        """The method's own keyword parameters (keyword-only ones, then ``extra_parameters``
        that a ``**params`` catch-all accepts)."""
        skip = {"bayer", "map_x", "map_y", "pattern", "sigma"}
        named = [p.name for p in inspect.signature(self.function).parameters.values()
                 if p.kind == p.KEYWORD_ONLY and p.name not in skip]
        return named + [name for name in self.extra_parameters if name not in named]


_REGISTRY: dict[str, Method] = {}


def register_method(name: str, *, description: str, reference: str = "", denoises: bool = False,
                    extra_parameters: tuple[str, ...] = ()):
    """Decorator that registers ``function`` under ``name`` for :func:`jdr.rectify`.

    ``extra_parameters`` names the options a ``**params`` argument of ``function`` accepts.
    """

    def decorate(function):
        if name in _REGISTRY and _REGISTRY[name].function is not function:
            raise ValueError(f"method '{name}' is already registered")
        _REGISTRY[name] = Method(name, function, description, reference, denoises, tuple(extra_parameters))
        return function

    return decorate


def methods() -> list[str]:
    """Names of the registered methods, sorted."""
    return sorted(_REGISTRY)


def get_method(name: str) -> Method:
    """The registered :class:`Method` called ``name``."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise JdrInputError(f"unknown method '{name}' (known: {', '.join(methods())})") from None


def rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, method: str = "bilinear",
            pattern: str = "RGGB", *, sigma: float | None = None, **params) -> np.ndarray:
    """Demosaick and rectify a Bayer mosaic onto the map's grid.

    Parameters
    ----------
    bayer : ndarray
        ``H x W`` mosaic (float in [0, 1], uint8 or uint16), even size.
    map_x, map_y : ndarray
        Reverse map: for each rectified pixel its location in the mosaic
        (``cv2.remap`` convention; :mod:`jdr.maps`).
    method : str
        A name from :func:`jdr.methods`.
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        Colour of the top-left 2 x 2 tile.
    sigma : float, optional
        Noise level in 8-bit units, for methods that use it (denoisers, ``joint``);
        methods that do not denoise ignore it.
    **params
        The method's own options (see its docstring).

    Returns
    -------
    ndarray
        float32 ``h x w x 3`` image in [0, 1], ``(h, w)`` the map's shape.
    """
    entry = get_method(method)
    pattern = check_pattern(pattern)
    bayer = check_bayer(bayer)
    map_x, map_y = check_map(map_x, map_y, bayer.shape)
    if sigma is not None and not (np.isfinite(sigma) and sigma >= 0):
        raise JdrInputError(f"sigma must be a finite number >= 0, got {sigma}")
    unknown = set(params) - set(entry.parameters())
    if unknown:
        raise JdrInputError(f"method '{method}' has no parameter {', '.join(sorted(unknown))} "
                            f"(it takes: {', '.join(entry.parameters()) or 'none'})")
    out = np.asarray(entry.function(bayer, map_x, map_y, pattern=pattern, sigma=sigma, **params))
    if out.shape != map_x.shape + (3,):
        raise RuntimeError(f"method '{method}' returned shape {out.shape}, expected {map_x.shape + (3,)}")
    return np.clip(out.astype(np.float32, copy=False), 0.0, 1.0)
