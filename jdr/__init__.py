"""jdr: joint demosaicking and rectification of fisheye camera images.

The public API is small:

- :func:`rectify` — every method, one call:
  ``jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern="RGGB", **params)``;
- :func:`methods` — the registered method names;
- submodules :mod:`jdr.cameras`, :mod:`jdr.maps`, :mod:`jdr.cfa`, :mod:`jdr.noise`,
  :mod:`jdr.metrics`, :mod:`jdr.datasets`, :mod:`jdr.synthetic`, :mod:`jdr.isp` (a camera's
  colours and the raw protocol's ISP), :mod:`jdr.dng` (Bayer DNG out, camera raw files in).

Reference: F. Lan, "Joint demosaicking / rectification of fisheye camera images
using multi-color graph Laplacian regularization", MSc thesis, York University
(2020); Lan, Yang, Cheung, Tan, arXiv:2006.11636.
"""

from importlib.metadata import PackageNotFoundError, version as _version

from . import cameras, cfa, datasets, dng, isp, maps, metrics, noise, synthetic
from .errors import JdrInputError
from .files import read_image, read_linear, write_image, write_linear
from .methods import get_method, methods, rectify, register_method

try:
    __version__ = _version("jdr")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["rectify", "methods", "get_method", "register_method", "read_image", "write_image", "read_linear",
           "write_linear", "JdrInputError", "cameras", "cfa", "datasets", "dng", "isp", "maps", "metrics", "noise",
           "synthetic", "__version__"]
