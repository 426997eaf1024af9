"""The method registry behind :func:`jdr.rectify`, and the plugin interface.

Three ways a method reaches :func:`jdr.rectify` (and ``jdr bench``):

- built in, registered with :func:`register_method`;
- an installed package that declares an entry point in the group ``jdr.methods``::

      [project.entry-points."jdr.methods"]
      mymethod = "mypackage.module:rectify"

  the entry point's name becomes the method name;
- a spec ``"module:function"`` or ``"path/to/file.py:function"`` for code that is
  not installed.

A plugin is a function ``f(bayer, map_x, map_y, pattern, sigma)`` that returns
the ``H x W x 3`` RGB image on the map's grid (float in [0, 1]); ``bayer`` is a
float32 mosaic in [0, 1], ``pattern`` one of ``"RGGB"``, ``"BGGR"``, ``"GRBG"``,
``"GBRG"``, ``sigma`` the noise level in 8-bit units or ``None``. Keyword-only
parameters of ``f`` become the method's options.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
import warnings
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Callable

import numpy as np

from ..cfa import check_bayer, check_pattern
from ..errors import JdrInputError
from ..maps import check_map

__all__ = ["Method", "register_method", "methods", "get_method", "rectify", "PLUGIN_GROUP", "MethodOutputError"]

#: Entry-point group through which installed packages add methods.
PLUGIN_GROUP = "jdr.methods"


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


class MethodOutputError(RuntimeError):
    """A method returned something that is not an ``h x w x 3`` image on the map's grid."""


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


_PLUGINS_LOADED = False


def _plugin_method(name: str, function: Callable, origin: str) -> Method:
    """Wrap a plugin ``f(bayer, map_x, map_y, pattern, sigma, **options)`` as a :class:`Method`."""
    if not callable(function):
        raise JdrInputError(f"{origin}: '{name}' is not a function")
    options = tuple(p.name for p in inspect.signature(function).parameters.values() if p.kind == p.KEYWORD_ONLY)

    def call(bayer, map_x, map_y, *, pattern, sigma=None, **params):
        return function(bayer, map_x, map_y, pattern, sigma, **params)

    call.__wrapped__ = function
    doc = (inspect.getdoc(function) or "").strip().splitlines()
    return Method(name, call, doc[0] if doc else f"plugin {origin}", reference=origin, extra_parameters=options)


def _load_entry_points() -> None:
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True
    for ep in entry_points(group=PLUGIN_GROUP):
        if ep.name in _REGISTRY:
            continue  # built-in names win; a plugin cannot shadow them
        try:
            function = ep.load()
        except Exception as exc:  # a broken plugin must not break the library
            warnings.warn(f"jdr: plugin '{ep.name}' ({ep.value}) failed to load: {exc}", stacklevel=2)
            continue
        if isinstance(function, Method):
            _REGISTRY[ep.name] = function
        else:
            _REGISTRY[ep.name] = _plugin_method(ep.name, function, f"entry point {ep.value}")


def _load_spec(spec: str) -> Method:
    """``module:function`` or ``path/file.py:function``."""
    target, _, attribute = spec.rpartition(":")
    if not target or not attribute.isidentifier():
        raise JdrInputError(f"method spec '{spec}' is not NAME, module:function or file.py:function")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise JdrInputError(f"{path}: no such plugin file (method '{spec}')")
        module_name = "jdr_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
        module = sys.modules.get(module_name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(loader_spec)
            try:
                loader_spec.loader.exec_module(module)
            except Exception as exc:
                raise JdrInputError(f"{path}: plugin failed to import: {type(exc).__name__}: {exc}") from None
            sys.modules[module_name] = module
    else:
        try:
            module = importlib.import_module(target)
        except Exception as exc:
            raise JdrInputError(f"method '{spec}': cannot import module '{target}': {exc}") from None
    function = getattr(module, attribute, None)
    if function is None:
        raise JdrInputError(f"method '{spec}': '{target}' has no attribute '{attribute}'")
    return function if isinstance(function, Method) else _plugin_method(spec, function, spec)


def methods() -> list[str]:
    """Names of the registered methods (built in and ``jdr.methods`` entry points), sorted."""
    _load_entry_points()
    return sorted(_REGISTRY)


def get_method(name: str) -> Method:
    """The :class:`Method` called ``name``: a registered name, an entry point of the
    ``jdr.methods`` group, or a ``module:function`` / ``file.py:function`` spec."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    _load_entry_points()
    if name in _REGISTRY:
        return _REGISTRY[name]
    if ":" in name:
        method = _load_spec(name)
        _REGISTRY[name] = method
        return method
    raise JdrInputError(f"unknown method '{name}' (known: {', '.join(methods())}; "
                        f"or give module:function or file.py:function)")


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
        A name from :func:`jdr.methods`, or a plugin spec ``module:function`` /
        ``path/file.py:function`` (see the module docstring).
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
        raise MethodOutputError(f"method '{method}' returned shape {out.shape}, expected {map_x.shape + (3,)}")
    if not np.issubdtype(out.dtype, np.floating):
        raise MethodOutputError(f"method '{method}' returned dtype {out.dtype}, expected a float image in [0, 1]")
    return np.clip(out.astype(np.float32, copy=False), 0.0, 1.0)
