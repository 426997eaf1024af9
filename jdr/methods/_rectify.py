"""One call for every method: :func:`rectify`."""

from __future__ import annotations

import numpy as np

from ..cfa import check_bayer, check_pattern
from ..errors import JdrInputError
from ..maps import check_map
from ._method import check_output
from ._registry import get_method

__all__ = ["rectify"]


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def rectify(bayer: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, method: str = "bilinear",
            pattern: str = "RGGB", *, sigma: float | None = None, noise=None, **params) -> np.ndarray:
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
        ``path/file.py:function`` (:mod:`jdr.methods._plugins`).
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        Colour of the top-left 2 x 2 tile.
    sigma : float, optional
        Noise level in 8-bit units, for methods that use it (denoisers, ``joint``);
        methods that do not denoise ignore it. With ``noise`` and no ``sigma``,
        the Gaussian level of the same mean variance
        (:meth:`jdr.noise.PoissonGaussian.equivalent_sigma`).
    noise : PoissonGaussian or str, optional
        Raw sensor noise of the mosaic (:func:`jdr.noise.parse_noise`): methods
        that declare a ``noise`` keyword receive it (the denoisers apply the
        variance-stabilising transform); others get only ``sigma``.
    **params
        The method's own options (see its docstring).

    Returns
    -------
    ndarray
        float32 ``h x w x 3`` image in [0, 1], ``(h, w)`` the map's shape.

    Raises
    ------
    JdrInputError
        Bad input or option (unknown, wrong type, refused by the method).
    MethodOutputError
        The method's result is not a finite ``h x w x 3`` float image near [0, 1]
        (see :func:`jdr.methods.check_output`); overshoot within
        :data:`jdr.methods.OUTPUT_RANGE` is clipped.

    Notes
    -----
    The method receives read-only views of ``bayer``, ``map_x`` and ``map_y``.
    """
    entry = get_method(method)
    pattern = check_pattern(pattern)
    bayer = check_bayer(bayer)
    map_x, map_y = check_map(map_x, map_y, bayer.shape)
    if sigma is not None and not (np.isfinite(sigma) and sigma >= 0):
        raise JdrInputError(f"sigma must be a finite number >= 0, got {sigma}")
    entry.validate_options(params, label=method)
    entry, params = entry.routed(params)  # an alias (joint[config=pnp]) runs its target
    if noise is not None:
        from ..noise import parse_noise

        noise = parse_noise(noise)
        if sigma is None:
            sigma = noise.equivalent_sigma(bayer)
        if entry.accepts_noise:
            params = dict(params, noise=noise)
    # Read-only views: a method that writes into its inputs (say ``map_x -= 1``) fails loudly
    # instead of changing what the caller, and the methods after it, receive.
    out = entry.function(_read_only(bayer), _read_only(map_x), _read_only(map_y), pattern=pattern, sigma=sigma,
                         **params)
    return check_output(out, map_x.shape, method)
