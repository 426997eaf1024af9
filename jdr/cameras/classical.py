"""The four classical fisheye projections, ``r = f g(theta)`` (Kannala and Brandt 2006, (1)-(4)).

- equidistant ``g = theta`` (thesis (4.2)), the lens of every dataset so far;
- equisolid ``g = 2 sin(theta / 2)``;
- stereographic ``g = 2 tan(theta / 2)``;
- orthographic ``g = sin(theta)``.

A field of view ``fov`` fixes ``f``: the image circle of that field of view just
fills the frame's width, ``f g(fov / 2) = W / 2`` (``SPEC.md`` section 7), so the
equidistant lens keeps ``f = W / fov`` px/rad. The centre is ``((W - 1) / 2,
(H - 1) / 2)`` unless given.

References
----------
J. Kannala and S. S. Brandt, "A generic camera model and calibration method for
conventional, wide-angle, and fish-eye lenses", IEEE TPAMI 28(8), 2006.
"""

from __future__ import annotations

import math
from typing import override

import numpy as np

from ..errors import JdrInputError
from ._base import RadialLens, check_frame, scale_centre

__all__ = ["ClassicalFisheye", "Equidistant", "Equisolid", "Stereographic", "Orthographic", "EquidistantFisheye",
           "CLASSICAL_MODELS"]


class ClassicalFisheye(RadialLens):
    """Base of the classical projections; see the module docstring.

    Parameters
    ----------
    width : int
        Frame width in pixels.
    height : int, optional
        Frame height; defaults to ``width`` (square frame).
    fov_deg : float
        Full field of view of the image circle in degrees.
    centre : (float, float), optional
        Principal point; defaults to the frame centre.
    """

    model = "classical"
    max_fov_deg = 360.0  # the largest field of view the projection can image

    def __init__(self, width: int, height: int | None = None, fov_deg: float = 180.0, *,
                 centre: tuple[float, float] | None = None):
        self.width, self.height = check_frame(width, width if height is None else height)
        fov = float(fov_deg)
        upper = "]" if self._images_limit else ")"
        if not (0 < fov < self.max_fov_deg or (fov == self.max_fov_deg and self._images_limit)):
            raise JdrInputError(f"{self.model} lens: fov must be in (0, {self.max_fov_deg:g}{upper} degrees, "
                                f"got {fov_deg}")
        self.fov_deg = fov
        self._centre = ((self.width - 1) / 2.0, (self.height - 1) / 2.0) if centre is None else \
            (float(centre[0]), float(centre[1]))

    _images_limit = True  # whether fov == max_fov_deg itself is imaged

    @staticmethod
    def g(theta):
        """The model's normalised projection ``g(theta) = r / f`` (Kannala and Brandt 2006, (1)-(4))."""
        raise NotImplementedError

    @staticmethod
    def g_inverse(value):
        """The angle ``theta`` whose ``g(theta)`` is ``value``."""
        raise NotImplementedError

    @property
    def focal_px(self) -> float:
        """``f`` in px (per radian for the equidistant lens): ``f g(fov / 2) = W / 2``."""
        return self.width / 2.0 / float(self.g(math.radians(self.fov_deg) / 2.0))

    @override
    @property
    def centre(self):
        return self._centre

    @override
    @property
    def max_theta(self) -> float:
        return math.radians(self.fov_deg) / 2.0

    @property
    def radius_px(self) -> float:
        """The image circle's radius, ``W / 2``."""
        return self.width / 2.0

    @override
    def radius_of(self, theta):
        return self.focal_px * self.g(theta)

    @override
    def theta_of(self, radius):
        return self.g_inverse(np.asarray(radius, dtype=np.float64) / self.focal_px)

    @override
    def scaled(self, width, height):
        sx, sy = self._check_scale(width, height)
        cx, cy = self._centre
        return CLASSICAL_MODELS[self.model](width, height, self.fov_deg, centre=(scale_centre(cx, sx), scale_centre(cy, sy)))

    @override
    def to_dict(self):
        return {"model": self.model, "width": self.width, "height": self.height, "fov_deg": self.fov_deg,
                "centre": list(self._centre)}

    def __eq__(self, other):
        return isinstance(other, ClassicalFisheye) and other.to_dict() == self.to_dict()

    def __repr__(self):
        return f"{type(self).__name__}({self.width}, {self.height}, fov_deg={self.fov_deg:g})"


class Equidistant(ClassicalFisheye):
    """Equidistant fisheye, ``r = f theta`` (thesis (4.2); Kannala and Brandt 2006, (2))."""

    model = "equidistant"

    @override
    @staticmethod
    def g(theta):
        return np.asarray(theta, dtype=np.float64)

    @override
    @staticmethod
    def g_inverse(value):
        return np.asarray(value, dtype=np.float64)

    @override
    def radius_of(self, theta):
        return np.asarray(theta, dtype=np.float64) * self.focal_px

    @override
    def theta_of(self, radius):
        return np.asarray(radius, dtype=np.float64) / self.focal_px


class Equisolid(ClassicalFisheye):
    """Equisolid-angle fisheye, ``r = 2 f sin(theta / 2)`` (Kannala and Brandt 2006, (3))."""

    model = "equisolid"

    @override
    @staticmethod
    def g(theta):
        return 2.0 * np.sin(np.asarray(theta, dtype=np.float64) / 2.0)

    @override
    @staticmethod
    def g_inverse(value):
        return 2.0 * np.arcsin(np.clip(np.asarray(value, dtype=np.float64) / 2.0, -1.0, 1.0))


class Stereographic(ClassicalFisheye):
    """Stereographic fisheye, ``r = 2 f tan(theta / 2)`` (Kannala and Brandt 2006, (1)); images < 360 deg."""

    model = "stereographic"
    _images_limit = False

    @override
    @staticmethod
    def g(theta):
        return 2.0 * np.tan(np.asarray(theta, dtype=np.float64) / 2.0)

    @override
    @staticmethod
    def g_inverse(value):
        return 2.0 * np.arctan(np.asarray(value, dtype=np.float64) / 2.0)


class Orthographic(ClassicalFisheye):
    """Orthographic fisheye, ``r = f sin(theta)`` (Kannala and Brandt 2006, (4)); images <= 180 deg."""

    model = "orthographic"
    max_fov_deg = 180.0

    @override
    @staticmethod
    def g(theta):
        return np.sin(np.asarray(theta, dtype=np.float64))

    @override
    @staticmethod
    def g_inverse(value):
        return np.arcsin(np.clip(np.asarray(value, dtype=np.float64), -1.0, 1.0))


CLASSICAL_MODELS = {cls.model: cls for cls in (Equidistant, Equisolid, Stereographic, Orthographic)}


class EquidistantFisheye(Equidistant):
    """The ideal equidistant fisheye on a square ``size x size`` frame (thesis (4.2)); see :class:`Equidistant`."""

    def __init__(self, size: int, fov_deg: float = 180.0):
        super().__init__(size, size, fov_deg)
