"""Camera models: the ideal equidistant fisheye and the pinhole (thesis section 4.1).

Conventions (``SPEC.md`` section 2, measured against Blender 5.3 renders):

- camera axes: x right, y down, z forward (OpenCV);
- pixel coordinates are 0-based pixel centres, principal point at ``(W - 1) / 2``
  (the convention of ``cv2.remap``);
- equidistant fisheye (4.2): ``r = f_f * theta`` with ``f_f = W / fov`` px/rad, the
  image circle inscribed in the square image;
- pinhole (4.1): ``f_p = focal_mm / sensor_mm * W`` px, horizontal sensor fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EquidistantFisheye", "Pinhole"]


@dataclass(frozen=True)
class EquidistantFisheye:
    """Ideal equidistant fisheye, ``r = f_f * theta`` (thesis (4.2)).

    Parameters
    ----------
    size : int
        Width and height of the square image in pixels.
    fov_deg : float
        Full field of view of the image circle in degrees (Blender ``fisheye_fov``).
    """

    size: int
    fov_deg: float

    @property
    def focal_px(self) -> float:
        """Focal length in px/rad: the image circle of diameter ``size`` spans the FOV."""
        return self.size / np.deg2rad(self.fov_deg)

    @property
    def centre(self) -> float:
        return (self.size - 1) / 2.0

    @property
    def radius_px(self) -> float:
        """Radius of the image circle in pixels."""
        return self.size / 2.0

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map camera-frame directions ``(..., 3)`` to pixel coordinates ``(x, y)``."""
        rays = np.asarray(rays, dtype=np.float64)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        lateral = np.hypot(x, y)
        theta = np.arctan2(lateral, z)
        scale = np.divide(self.focal_px * theta, lateral, out=np.zeros_like(theta), where=lateral > 0)
        return self.centre + scale * x, self.centre + scale * y

    def unproject(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Map pixel coordinates to unit camera-frame directions ``(..., 3)``."""
        dx = np.asarray(px, dtype=np.float64) - self.centre
        dy = np.asarray(py, dtype=np.float64) - self.centre
        r = np.hypot(dx, dy)
        theta = r / self.focal_px
        s = np.divide(np.sin(theta), r, out=np.full_like(r, 1.0 / self.focal_px), where=r > 0)
        return np.stack([s * dx, s * dy, np.cos(theta)], axis=-1)


@dataclass(frozen=True)
class Pinhole:
    """Ideal pinhole camera (thesis (4.1)) with a square image and horizontal sensor fit.

    Parameters
    ----------
    size : int
        Width and height of the square image in pixels.
    focal_mm, sensor_mm : float
        Lens focal length and sensor width (Blender ``lens`` and ``sensor_width``).
    """

    size: int
    focal_mm: float = 16.0
    sensor_mm: float = 36.0

    @property
    def focal_px(self) -> float:
        return self.focal_mm / self.sensor_mm * self.size

    @property
    def centre(self) -> float:
        return (self.size - 1) / 2.0

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, ``2 atan(w / 2 f)`` (4.1)."""
        return float(np.rad2deg(2.0 * np.arctan(self.sensor_mm / (2.0 * self.focal_mm))))

    def matrix(self) -> np.ndarray:
        """The intrinsic matrix P of (4.4)."""
        f, c = self.focal_px, self.centre
        return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rays = np.asarray(rays, dtype=np.float64)
        z = rays[..., 2]
        return self.centre + self.focal_px * rays[..., 0] / z, self.centre + self.focal_px * rays[..., 1] / z

    def unproject(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Map pixel coordinates to (non-normalised) directions with z = 1."""
        x = (np.asarray(px, dtype=np.float64) - self.centre) / self.focal_px
        y = (np.asarray(py, dtype=np.float64) - self.centre) / self.focal_px
        return np.stack([x, y, np.ones_like(x)], axis=-1)
