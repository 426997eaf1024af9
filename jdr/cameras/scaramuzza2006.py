"""Scaramuzza's omnidirectional camera model (the OCamCalib toolbox).

A sensor point ``(u', v')`` relative to the centre, after the affine correction
``[u; v] = [[c, d], [e, 1]] [u'; v'] + [xc; yc]``, back-projects to the ray
``(u', v', f(rho))`` with ``f(rho) = a0 + a2 rho^2 + ...`` (``pol``; ``rho = |(u', v')|``);
``invpol`` approximates the inverse, ``rho`` as a polynomial in the ray's elevation.
OCamCalib orders coordinates (row, column) and its rays point along -z; this
class turns both to jdr's conventions (x = column, y = row, z forward) and refines
``invpol``'s estimate with Newton steps on ``pol``, so projection and
back-projection are exact inverses.

References
----------
D. Scaramuzza, A. Martinelli and R. Siegwart, "A toolbox for easily calibrating
omnidirectional cameras", IROS 2006; and "A flexible technique for accurate
omnidirectional camera calibration and structure from motion", ICVS 2006.
OCamCalib ``ocam_functions.c`` (``cam2world``, ``world2cam``, ``get_ocam_model``).
"""

from __future__ import annotations

from typing import override

import numpy as np

from ..errors import JdrInputError
from ._base import Lens, _angles, check_frame, scale_centre

__all__ = ["Scaramuzza"]


class Scaramuzza(Lens):
    """OCamCalib's omnidirectional model, in the units of its ``calib_results.txt``.

    Parameters
    ----------
    pol : sequence of float
        ``a0, a1, a2, ...`` of the direct polynomial (``ocam_model.ss``).
    invpol : sequence of float or None
        The inverse polynomial (``ocam_model.invpol``); None to invert ``pol`` only numerically.
    xc, yc : float
        The centre as OCamCalib writes it: row, then column, 0-based.
    c, d, e : float
        The affine parameters.
    width, height : int
        The frame the calibration belongs to.
    """

    model = "scaramuzza"

    def __init__(self, pol, invpol, xc: float, yc: float, c: float, d: float, e: float, width: int, height: int):
        self.width, self.height = check_frame(width, height)
        self.pol = np.asarray(pol, dtype=np.float64).reshape(-1)
        self.invpol = None if invpol is None else np.asarray(invpol, dtype=np.float64).reshape(-1)
        if self.pol.size < 2 or not np.isfinite(self.pol).all():
            raise JdrInputError(f"Scaramuzza lens: pol needs at least 2 finite coefficients, got {self.pol.size}")
        if self.invpol is not None and (self.invpol.size < 1 or not np.isfinite(self.invpol).all()):
            raise JdrInputError("Scaramuzza lens: invpol holds no finite coefficients")
        self.xc, self.yc, self.c, self.d, self.e = (float(v) for v in (xc, yc, c, d, e))
        if not np.isfinite([self.xc, self.yc, self.c, self.d, self.e]).all() or abs(self.c - self.d * self.e) < 1e-9:
            raise JdrInputError("Scaramuzza lens: the affine matrix [[c, d], [e, 1]] must be finite and invertible")
        if self.pol[0] >= 0:
            raise JdrInputError(f"Scaramuzza lens: pol[0] must be negative (rays look along -z), got {self.pol[0]:g}")
        self._rho_max, self._max_theta = self._monotone_limit()

    def _angle(self, rho):
        """Angle from the optical axis of the ray through radius ``rho``."""
        return np.arctan2(rho, -np.polynomial.polynomial.polyval(rho, self.pol))

    def _monotone_limit(self) -> tuple[float, float]:
        """Largest radius (and its angle) up to which the angle grows with rho, searched to the frame's corners."""
        corners = np.array([[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]])
        reach = float(np.max(np.hypot(*self._sensor(corners[:, 0], corners[:, 1])))) * 1.05
        rho = np.linspace(0.0, reach, 20001)
        angle = self._angle(rho)
        falling = np.nonzero(np.diff(angle) <= 0)[0]
        end = falling[0] if falling.size else rho.size - 1
        if end < 2:
            raise JdrInputError("Scaramuzza lens: the ray angle does not grow with the radius; pol is not a lens")
        return float(rho[end]), float(angle[end])

    def _sensor(self, px, py):
        """Pixel (column, row) to the centred sensor point (row-like u', column-like v') of OCamCalib."""
        row = np.asarray(py, dtype=np.float64) - self.xc
        col = np.asarray(px, dtype=np.float64) - self.yc
        inv = 1.0 / (self.c - self.d * self.e)
        return inv * (row - self.d * col), inv * (-self.e * row + self.c * col)

    @override
    @property
    def centre(self):
        return self.yc, self.xc

    @override
    @property
    def max_theta(self):
        return self._max_theta

    @override
    def unproject(self, px, py):
        up, vp = self._sensor(px, py)
        zp = np.polynomial.polynomial.polyval(np.hypot(up, vp), self.pol)
        # OCamCalib (x down, y right, z back) -> jdr (x right, y down, z forward)
        rays = np.stack([vp, up, -zp], axis=-1)
        return rays / np.linalg.norm(rays, axis=-1, keepdims=True)

    @override
    def project(self, rays):
        x, y, lateral, theta = _angles(rays)
        inside = theta <= self._max_theta
        theta = np.minimum(theta, self._max_theta)
        if self.invpol is not None:
            rho = np.polynomial.polynomial.polyval(theta - np.pi / 2, self.invpol)  # invpol takes the elevation
            rho = np.clip(rho, 0.0, self._rho_max)
        else:
            rho = self._rho_max * theta / self._max_theta
        derivative = np.polynomial.polynomial.polyder(self.pol)
        for _ in range(30):
            q = -np.polynomial.polynomial.polyval(rho, self.pol)
            dq = -np.polynomial.polynomial.polyval(rho, derivative)
            slope = (q - rho * dq) / (rho**2 + q**2)
            step = np.divide(np.arctan2(rho, q) - theta, slope, out=np.zeros_like(rho), where=slope > 0)
            rho = np.clip(rho - step, 0.0, self._rho_max)
            if np.all(np.abs(step) < 1e-11):
                break
        scale = np.divide(rho, lateral, out=np.zeros_like(rho), where=lateral > 0)
        u, v = scale * y, scale * x  # OCamCalib's (row, column) offsets
        row = u * self.c + v * self.d + self.xc
        col = u * self.e + v + self.yc
        return np.where(inside, col, np.nan), np.where(inside, row, np.nan)

    @override
    def scaled(self, width, height):
        sx, sy = self._check_scale(width, height)
        s = (sx + sy) / 2.0
        pol = self.pol * s ** (1.0 - np.arange(self.pol.size))  # f'(rho') = s f(rho' / s)
        invpol = None if self.invpol is None else self.invpol * s
        return Scaramuzza(pol, invpol, scale_centre(self.xc, sy), scale_centre(self.yc, sx), self.c, self.d, self.e,
                          width, height)

    @override
    def to_dict(self):
        return {"model": self.model, "width": self.width, "height": self.height, "pol": self.pol.tolist(),
                "invpol": None if self.invpol is None else self.invpol.tolist(), "xc": self.xc, "yc": self.yc,
                "c": self.c, "d": self.d, "e": self.e}

    def __eq__(self, other):
        return isinstance(other, Scaramuzza) and other.to_dict() == self.to_dict()

    def __repr__(self):
        return (f"Scaramuzza(pol={np.round(self.pol, 8).tolist()}, centre=({self.yc:.2f}, {self.xc:.2f}), "
                f"{self.width} x {self.height})")
