"""Methods made for white Gaussian noise, on raw Poisson-Gaussian mosaics.

Through the variance-stabilising transform (Makitalo and Foi 2013).

References
----------
- ``makitalo2013gat``: M. Makitalo, A. Foi, "Optimal inversion of the generalized Anscombe
  transformation for Poisson-Gaussian noise", IEEE TIP 22(1), 2013.
"""

from __future__ import annotations

import numpy as np

from ..noise import anscombe, inverse_anscombe

__all__ = ["stabilised"]


def stabilised(function, bayer, map_x, map_y, *, pattern, noise, **params) -> np.ndarray:
    """Run ``function`` (a Gaussian-noise method) on a Poisson-Gaussian mosaic.

    The mosaic goes through the generalised Anscombe transform of ``noise`` (its
    quantisation step's variance, ``q^2 / 12``, added to the read noise), is
    scaled so that [0, 1] maps to [0, 1], and the method runs there at the
    sigma of unit variance; its output goes back through the exact unbiased
    inverse (:func:`jdr.noise.inverse_anscombe`). The transform is pixelwise, so
    the same map applies.
    """
    model = noise.quantisation_included()
    low, high = (float(anscombe(np.array(v), model)) for v in (0.0, 1.0))
    span = high - low
    transformed = ((anscombe(bayer, model) - low) / span).astype(np.float32)
    out = function(transformed, map_x, map_y, pattern=pattern, sigma=255.0 / span, **params)
    return inverse_anscombe(np.asarray(out, dtype=np.float64) * span + low, model).astype(np.float32)
