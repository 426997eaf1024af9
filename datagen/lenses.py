"""``jdr render --lens-random``: a lens drawn for every view, from a realistic range.

:func:`random_lens` draws one of four models with the probabilities of
:data:`MODEL_WEIGHTS`: the equidistant, equisolid and stereographic projections
(Kannala and Brandt 2006, (1)-(4)), or a Kannala-Brandt polynomial (their (6),
OpenCV's ``cv2.fisheye``) whose coefficients lie in the range that calibrations of
real 180-200 deg lenses give (:data:`KB_RANGES`). The field of view is uniform in
:data:`FOV_RANGE`; the image circle fills 88-100 % of the frame's width (the
classical models fill all of it: their focal length is set by it); the principal
point moves from the frame's centre by up to :data:`MAX_CENTRE_SHIFT` of the width
each way. A drawn lens renders through its Blender twin (:func:`datagen.twin.twin_for`:
an equidistant master resampled through the lens wherever no Blender camera is it),
and the view's exact map is that of the rendered lens.

References
----------
- ``kannala2006``: J. Kannala and S. S. Brandt, "A generic camera model and calibration method for
  conventional, wide-angle, and fish-eye lenses", IEEE TPAMI 28(8), 2006.
"""

from __future__ import annotations

import math

import numpy as np

from jdr.cameras import CLASSICAL_MODELS, KannalaBrandt, Lens
from jdr.errors import JdrInputError

__all__ = ["random_lens", "MODEL_WEIGHTS", "FOV_RANGE", "KB_RANGES", "MAX_CENTRE_SHIFT", "LENS_STREAM"]

#: The models drawn and their probabilities.
MODEL_WEIGHTS = {"equidistant": 0.3, "equisolid": 0.2, "stereographic": 0.2, "kannala_brandt": 0.3}
#: Full field of view of the image circle (deg).
FOV_RANGE = (150.0, 200.0)
#: Uniform ranges of the Kannala-Brandt coefficients ``k1 .. k4`` (OpenCV calibrations of 180-200 deg lenses
#: give ``|k1|`` up to a few hundredths, the higher terms smaller).
KB_RANGES = ((-0.05, 0.05), (-0.02, 0.02), (-0.005, 0.005), (-0.001, 0.001))
#: The largest shift of the principal point from the frame's centre, as a share of the width, each way.
MAX_CENTRE_SHIFT = 0.02
#: The random stream of the lenses (apart from the scenes' 0-8).
LENS_STREAM = 64


def random_lens(rng: np.random.Generator, frame: tuple[int, int]) -> Lens:
    """A lens for a ``(W, H)`` frame drawn from the module docstring's distribution.

    Raises
    ------
    JdrInputError
        A frame too small for a fisheye (under 16 px).
    """
    width, height = (int(v) for v in frame)
    if min(width, height) < 16:
        raise JdrInputError(f"--lens-random needs a frame of at least 16 px, got {width} x {height}")
    models = list(MODEL_WEIGHTS)
    model = models[int(rng.choice(len(models), p=list(MODEL_WEIGHTS.values())))]
    fov = float(rng.uniform(*FOV_RANGE))
    shift = rng.uniform(-MAX_CENTRE_SHIFT, MAX_CENTRE_SHIFT, 2) * width
    centre = ((width - 1) / 2 + float(shift[0]), (height - 1) / 2 + float(shift[1]))
    if model != "kannala_brandt":
        return CLASSICAL_MODELS[model](width, height, fov, centre=centre)
    theta = math.radians(fov) / 2
    t2 = theta * theta
    for _ in range(100):  # coefficients whose theta_d still rises at the field stop (almost always the first)
        D = [float(rng.uniform(*r)) for r in KB_RANGES]
        if 1 + t2 * (3 * D[0] + t2 * (5 * D[1] + t2 * (7 * D[2] + t2 * 9 * D[3]))) > 0.2:
            break
    theta_d = theta * (1 + t2 * (D[0] + t2 * (D[1] + t2 * (D[2] + t2 * D[3]))))
    f = float(rng.uniform(0.88, 1.0)) * min(width, height) / 2 / theta_d
    K = [[f, 0.0, centre[0]], [0.0, f, centre[1]], [0.0, 0.0, 1.0]]
    return KannalaBrandt(K, D, width, height, fov_deg=fov)
