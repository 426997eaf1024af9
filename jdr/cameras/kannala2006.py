"""The Kannala-Brandt fisheye model as OpenCV's ``cv2.fisheye`` implements it.

``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)`` (Kannala
and Brandt 2006, (6), four terms), the image point ``theta_d (cos phi, sin phi)``
then goes through ``K`` (``fx``, ``fy``, skew ``alpha = K[0, 1] / fx``, ``cx``,
``cy``). With ``D = 0`` the model is the equidistant lens with ``f = fx`` (thesis
(4.2)). ``cv2.fisheye.calibrate`` writes its skew into ``K[0, 1]``, but
``cv2.fisheye.projectPoints`` takes it as a separate ``alpha`` and
``initUndistortRectifyMap`` ignores it; jdr applies it (zero when calibrated with
``CALIB_FIX_SKEW``, as ``jdr calibrate`` does).

References
----------
J. Kannala and S. S. Brandt, "A generic camera model and calibration method for
conventional, wide-angle, and fish-eye lenses", IEEE TPAMI 28(8), 2006.
OpenCV, ``modules/calib3d/src/fisheye.cpp`` (``cv::fisheye::projectPoints``).
"""

from __future__ import annotations

from typing import override

import numpy as np

from ..errors import JdrInputError
from ._base import Lens, _angles, check_frame, newton_inverse, scale_centre

__all__ = ["KannalaBrandt"]


class KannalaBrandt(Lens):
    """OpenCV's fisheye camera (``cv2.fisheye``): intrinsics ``K`` and distortion ``D = (k1, k2, k3, k4)``.

    Parameters
    ----------
    K : array_like
        3 x 3 camera matrix ``[[fx, fx * alpha, cx], [0, fy, cy], [0, 0, 1]]``.
    D : array_like
        The four coefficients ``k1 .. k4``.
    width, height : int
        The frame the calibration belongs to.
    fov_deg : float, optional
        The lens's field stop: rays more than ``fov_deg / 2`` off the axis are not imaged (a real
        fisheye's image circle). None: every ray up to where ``theta_d`` stops increasing.
    """

    model = "kannala_brandt"

    def __init__(self, K, D, width: int, height: int, *, fov_deg: float | None = None):
        self.width, self.height = check_frame(width, height)
        K = np.asarray(K, dtype=np.float64)
        D = np.asarray(D, dtype=np.float64).reshape(-1)
        if K.shape != (3, 3) or not np.isfinite(K).all():
            raise JdrInputError(f"Kannala-Brandt lens: K must be a finite 3 x 3 matrix, got shape {K.shape}")
        if D.size != 4 or not np.isfinite(D).all():
            raise JdrInputError(f"Kannala-Brandt lens: D must be 4 finite numbers (k1..k4), got {D.size}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise JdrInputError(f"Kannala-Brandt lens: focal lengths must be positive, got fx = {K[0, 0]:g}, "
                                f"fy = {K[1, 1]:g}")
        self.K, self.D = K.copy(), D.copy()
        self.K.setflags(write=False)
        self.D.setflags(write=False)
        self._max_theta = self._fold = self._monotone_limit()
        self.fov_deg = None if fov_deg is None else float(fov_deg)
        if self.fov_deg is not None:
            if not 0.0 < self.fov_deg <= 360.0:
                raise JdrInputError(f"Kannala-Brandt lens: fov must be in (0, 360] degrees, got {fov_deg}")
            self._max_theta = min(self._max_theta, float(np.deg2rad(self.fov_deg)) / 2.0)
        if self._max_theta < np.deg2rad(10.0):
            raise JdrInputError(f"Kannala-Brandt lens: theta_d(theta) stops increasing at "
                                f"{np.rad2deg(self._max_theta):.1f} deg; D = {D.tolist()} is not a fisheye lens")

    def _monotone_limit(self) -> float:
        """The angle where ``theta_d(theta)`` stops increasing (the model folds back beyond it), at most pi."""
        theta = np.linspace(0.0, np.pi, 20001)
        falling = np.nonzero(self._derivative(theta) <= 0)[0]
        return float(theta[falling[0] - 1]) if falling.size else float(np.pi)

    def distort(self, theta):
        """``theta_d`` of (6)."""
        t2 = np.asarray(theta, dtype=np.float64) ** 2
        k1, k2, k3, k4 = self.D
        return theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _derivative(self, theta):
        t2 = np.asarray(theta, dtype=np.float64) ** 2
        k1, k2, k3, k4 = self.D
        return 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))

    @override
    @property
    def centre(self):
        return float(self.K[0, 2]), float(self.K[1, 2])

    @override
    @property
    def max_theta(self):
        return self._max_theta

    @override
    def project(self, rays):
        x, y, lateral, theta = _angles(rays)
        inside = theta <= self._max_theta
        theta_d = self.distort(np.minimum(theta, self._max_theta))
        scale = np.divide(theta_d, lateral, out=np.zeros_like(theta_d), where=lateral > 0)
        # on the axis the direction is undefined, the point the centre (OpenCV's cdist = 1 case)
        a, b = scale * x, scale * y
        fx, skew, cx = self.K[0]
        fy, cy = self.K[1, 1], self.K[1, 2]
        u = fx * a + skew * b + cx
        v = fy * b + cy
        return np.where(inside, u, np.nan), np.where(inside, v, np.nan)

    @override
    def unproject(self, px, py):
        fx, skew, cx = self.K[0]
        fy, cy = self.K[1, 1], self.K[1, 2]
        b = (np.asarray(py, dtype=np.float64) - cy) / fy
        a = (np.asarray(px, dtype=np.float64) - cx - skew * b) / fx
        theta_d = np.hypot(a, b)
        # up to the fold, not the field stop: a pixel outside the image circle unprojects beyond the stop
        theta = newton_inverse(self.distort, self._derivative, theta_d, np.minimum(theta_d, self._fold),
                               high=self._fold)
        s = np.divide(np.sin(theta), theta_d, out=np.zeros_like(theta_d), where=theta_d > 0)
        return np.stack([s * a, s * b, np.cos(theta)], axis=-1)

    @override
    def scaled(self, width, height):
        sx, sy = self._check_scale(width, height)
        K = self.K.copy()
        K[0, 0] *= sx
        K[0, 1] *= sx
        K[1, 1] *= sy
        K[0, 2] = scale_centre(K[0, 2], sx)
        K[1, 2] = scale_centre(K[1, 2], sy)
        return KannalaBrandt(K, self.D, width, height, fov_deg=self.fov_deg)

    @override
    def to_dict(self):
        described = {"model": self.model, "width": self.width, "height": self.height, "K": self.K.tolist(),
                     "D": self.D.tolist()}
        if self.fov_deg is not None:  # a calibration has none: its description stays as it was
            described["fov_deg"] = self.fov_deg
        return described

    def __eq__(self, other):
        return isinstance(other, KannalaBrandt) and other.to_dict() == self.to_dict()

    def __repr__(self):
        return (f"KannalaBrandt(fx={self.K[0, 0]:.3f}, fy={self.K[1, 1]:.3f}, c=({self.K[0, 2]:.3f}, "
                f"{self.K[1, 2]:.3f}), D={np.round(self.D, 6).tolist()}, {self.width} x {self.height}"
                + ("" if self.fov_deg is None else f", fov_deg={self.fov_deg:g}") + ")")
