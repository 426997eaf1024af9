"""Blender's fisheye lens polynomial (Cycles ``FISHEYE_LENS_POLYNOMIAL``), and fits of it to other lenses.

Cycles (``kernel/camera/projection.h``, ``fisheye_lens_polynomial_to_direction``)
takes the sensor point in millimetres, ``r = |(u - 1/2) w, (v - 1/2) h|`` with
the sensor ``w x h`` mm (horizontal fit: ``w = sensor_width``, ``h = w H / W``),
and sets the off-axis angle to ``theta = -(k0 + k1 r + k2 r^2 + k3 r^3 + k4 r^4)``
along the point's azimuth; rays beyond ``fisheye_fov / 2`` are black. Measured
with bpy 5.3 on a 96 x 64 frame: the image circle is round (square pixels) and
``fisheye_fov`` clips it (``k1 = -pi / 36`` rad/mm, 120 deg: radius 32 px). In
pixels, ``r = |p - c| w / W`` with ``c = ((W - 1) / 2, (H - 1) / 2)``.

Blender's own ``FISHEYE_EQUIDISTANT`` camera is not round on a non-square
frame (it fills the frame with an ellipse), so twins of equidistant lenses on
such frames use this polynomial with ``k1 = -fov / w`` alone, which is exact.
"""

from __future__ import annotations

import math
from typing import override

import numpy as np

from ..errors import JdrInputError
from ._base import RadialLens, check_frame, newton_inverse

__all__ = ["BlenderPolynomial", "fit_blender_polynomial"]


class BlenderPolynomial(RadialLens):
    """Cycles' fisheye lens polynomial; see the module docstring.

    Parameters
    ----------
    coefficients : sequence of 5 float
        ``k0 .. k4`` (Blender ``fisheye_polynomial_k0`` .. ``k4``; radians per mm^i).
    width, height : int
        Frame size in pixels.
    sensor_mm : float
        Sensor width in mm (horizontal fit).
    fov_deg : float
        Blender's ``fisheye_fov``: rays beyond half of it are not imaged.
    """

    model = "blender_polynomial"

    def __init__(self, coefficients, width: int, height: int | None = None, *, sensor_mm: float = 36.0,
                 fov_deg: float = 180.0):
        self.width, self.height = check_frame(width, width if height is None else height)
        k = np.asarray(coefficients, dtype=np.float64).reshape(-1)
        if k.size != 5 or not np.isfinite(k).all():
            raise JdrInputError(f"Blender lens polynomial: want 5 finite coefficients k0..k4, got {k.size}")
        if not (0 < float(fov_deg) <= 360) or not (float(sensor_mm) > 0):
            raise JdrInputError(f"Blender lens polynomial: fov must be in (0, 360] and the sensor width "
                                f"positive, got {fov_deg} deg and {sensor_mm} mm")
        self.coefficients = k
        self.sensor_mm = float(sensor_mm)
        self.fov_deg = float(fov_deg)
        self._mm_per_px = self.sensor_mm / self.width
        corner = math.hypot(self.width / 2.0, self.height / 2.0)
        radius = np.linspace(0.0, corner, 8193)
        theta = self.theta_of(radius)
        if theta[1] <= theta[0]:
            raise JdrInputError(f"Blender lens polynomial: theta = -(k0 + k1 r + ...) does not grow from the centre for "
                                f"{k.tolist()}; the coefficients' sign is negative for a lens (Blender's convention)")
        limit = math.radians(self.fov_deg) / 2.0
        rising = np.diff(theta) > 0
        reach = np.nonzero(theta[1:] >= limit)[0]
        end = reach[0] + 1 if reach.size else radius.size - 1
        if not rising[:end].all():
            where = radius[np.nonzero(~rising[:end])[0][0]]
            raise JdrInputError(f"Blender lens polynomial {k.tolist()} is not monotone over the image circle "
                                f"(theta stops growing at r = {where:.1f} px)")
        self._radius = float(radius[end])
        self._max_theta = min(limit, float(theta[end]))
        if reach.size:  # the exact radius of fov / 2, between the two samples that bracket it
            self._radius = float(self.radius_of(limit))
            self._max_theta = limit

    @override
    @property
    def centre(self):
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    @override
    @property
    def max_theta(self):
        return self._max_theta

    @property
    def radius_px(self):
        """Radius where theta reaches ``fov / 2`` (None where the circle is beyond the frame's corners)."""
        corner = math.hypot(self.width / 2.0, self.height / 2.0)
        return None if self._radius >= corner else self._radius

    @override
    def theta_of(self, radius):
        r_mm = np.asarray(radius, dtype=np.float64) * self._mm_per_px
        return -np.polynomial.polynomial.polyval(r_mm, self.coefficients)

    def _slope(self, radius):
        derivative = np.polynomial.polynomial.polyder(self.coefficients)
        return -np.polynomial.polynomial.polyval(np.asarray(radius) * self._mm_per_px, derivative) * self._mm_per_px

    @override
    def radius_of(self, theta):
        theta = np.asarray(theta, dtype=np.float64)
        slope0 = float(self._slope(0.0)) or 1e-3
        start = np.maximum(theta - self.theta_of(0.0), 0.0) / slope0
        return newton_inverse(self.theta_of, self._slope, theta, start, high=self._radius)

    @override
    def scaled(self, width, height):
        self._check_scale(width, height)
        return BlenderPolynomial(self.coefficients, width, height, sensor_mm=self.sensor_mm, fov_deg=self.fov_deg)

    @override
    def to_dict(self):
        return {"model": self.model, "width": self.width, "height": self.height,
                "coefficients": self.coefficients.tolist(), "sensor_mm": self.sensor_mm, "fov_deg": self.fov_deg}

    def __eq__(self, other):
        return isinstance(other, BlenderPolynomial) and other.to_dict() == self.to_dict()

    def __repr__(self):
        return f"BlenderPolynomial({self.coefficients.tolist()}, {self.width} x {self.height}, fov {self.fov_deg:g})"


def fit_blender_polynomial(lens, *, sensor_mm: float = 36.0) -> tuple[BlenderPolynomial, float]:
    """Blender's polynomial closest to a radial ``lens`` over its image, and the fit's worst error in px.

    Least squares of ``theta(r)`` with ``k0 = 0`` (the axis maps to the centre)
    on radii from the centre to the farthest imaged point (the frame's corner or
    the image circle), weighted so that each pixel of the frame counts once; the
    worst error is measured in pixels along the radius (``|r_fit(theta) - r(theta)|``)
    on a dense grid. Measured at 640 x 480 (180 deg): equisolid 0.11 px,
    stereographic 0.12 px; an orthographic lens near 180 deg (infinite slope at
    the rim) cannot be followed. The lens
    must have square pixels, its centre at the frame's centre (Blender's), and no
    skew; others are refused with the reason.
    """
    width, height = lens.width, lens.height
    cx, cy = lens.centre
    if abs(cx - (width - 1) / 2) > 1e-6 or abs(cy - (height - 1) / 2) > 1e-6:
        raise JdrInputError(f"{lens!r}: Blender's lens is centred; this one's centre is ({cx:.2f}, {cy:.2f}), "
                            f"not ({(width - 1) / 2:.2f}, {(height - 1) / 2:.2f})")
    corner = math.hypot(width / 2.0, height / 2.0)
    radius = np.linspace(0.0, corner, 4097)
    if isinstance(lens, RadialLens):
        theta = lens.theta_of(radius)
    else:  # e.g. Kannala-Brandt: along the x axis, checked against y below
        rays = lens.unproject(cx + radius, np.full_like(radius, cy))
        theta = np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2])
        rays_y = lens.unproject(np.full_like(radius, cx), cy + radius)
        theta_y = np.arctan2(np.hypot(rays_y[:, 0], rays_y[:, 1]), rays_y[:, 2])
        if np.max(np.abs(theta_y - theta)[radius < min(width, height) / 2]) > 1e-4:
            raise JdrInputError(f"{lens!r}: pixels are not square (fx != fy); Blender's lens is radially symmetric")
    keep = theta <= lens.max_theta
    radius_fit, theta_fit = radius[keep], theta[keep]
    mm = radius_fit * sensor_mm / width
    weights = np.sqrt(np.maximum(radius_fit, 0.5))  # a ring holds ~ r pixels
    # k0 = 0: a ray on the axis lands on the centre (a free k0 leaves a blind disc around it)
    basis = np.stack([mm**i for i in range(1, 5)], axis=1) * weights[:, None]
    scale = np.abs(basis).max(axis=0)
    solution, *_ = np.linalg.lstsq(basis / scale, -theta_fit * weights, rcond=None)
    coefficients = np.concatenate([[0.0], solution / scale])
    fov_deg = min(360.0, math.degrees(2.0 * lens.max_theta))
    fitted = BlenderPolynomial(coefficients, width, height, sensor_mm=sensor_mm, fov_deg=fov_deg)
    inside = theta_fit <= fitted.max_theta
    error = np.abs(fitted.radius_of(theta_fit[inside]) - radius_fit[inside])
    return fitted, float(error.max())
