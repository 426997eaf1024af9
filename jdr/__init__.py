"""jdr: joint demosaicking and rectification of fisheye camera images.

The public API is small:

- :func:`rectify` — every method, one call:
  ``jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern="RGGB", **params)``;
- :func:`methods` — the registered method names;
- submodules :mod:`jdr.cameras`, :mod:`jdr.maps`, :mod:`jdr.cfa`, :mod:`jdr.noise`,
  :mod:`jdr.metrics`, :mod:`jdr.datasets`, :mod:`jdr.synthetic`, :mod:`jdr.isp` (a camera's
  colours and the raw protocol's ISP), :mod:`jdr.dng` (Bayer DNG out, camera raw files in),
  :mod:`jdr.photos` (demosaicked photos through a map).

Everything loads when first used (``jdr.maps`` on ``jdr.maps``, the methods on
``jdr.rectify``): ``import jdr`` costs no heavy library, so neither does ``jdr --version``.

Reference: F. Lan, "Joint demosaicking / rectification of fisheye camera images
using multi-color graph Laplacian regularization", MSc thesis, York University
(2020); Lan, Yang, Cheung, Tan, arXiv:2006.11636.
"""

from importlib import import_module as _import_module
from importlib.metadata import PackageNotFoundError, version as _version

from .errors import JdrInputError

try:
    __version__ = _version("jdr")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

_SUBMODULES = ("cameras", "cfa", "datasets", "dng", "isp", "maps", "metrics", "noise", "synthetic", "photos",
               "methods", "files", "citations", "learn", "environment", "cluster")
# jdr.methods is the subpackage and, called, the method names (jdr.methods(): its module is callable)
_FUNCTIONS = {"rectify": "methods", "get_method": "methods", "register_method": "methods",
              "read_image": "files", "write_image": "files", "read_linear": "files", "write_linear": "files"}

__all__ = ["rectify", "methods", "get_method", "register_method", "read_image", "write_image", "read_linear",
           "write_linear", "JdrInputError", "cameras", "cfa", "datasets", "dng", "isp", "maps", "metrics", "noise",
           "synthetic", "photos", "__version__"]


def __getattr__(name: str):
    """The submodules and the public functions, imported on first use (PEP 562)."""
    if name in _SUBMODULES:
        return _import_module(f".{name}", __name__)
    if name in _FUNCTIONS:
        value = getattr(_import_module(f".{_FUNCTIONS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jdr' has no attribute '{name}'")


def __dir__():
    return sorted(set(globals()) | set(__all__))
