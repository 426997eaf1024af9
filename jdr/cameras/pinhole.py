"""The rectified target: an ideal pinhole camera (thesis (4.1), (4.4))."""

from __future__ import annotations

import numpy as np

from ._base import check_frame

__all__ = ["Pinhole"]


class Pinhole:
    """Ideal pinhole camera with square pixels and horizontal sensor fit (thesis (4.1)).

    ``f_p = focal_mm / sensor_mm * W`` px (the sensor width spans the frame width,
    Blender's ``HORIZONTAL`` fit), principal point ``((W - 1) / 2, (H - 1) / 2)``.

    Parameters
    ----------
    width : int
        Frame width in pixels.
    focal_mm, sensor_mm : float
        Lens focal length and sensor width (Blender ``lens`` and ``sensor_width``).
    height : int, optional
        Frame height; defaults to ``width``.
    """

    def __init__(self, width: int, focal_mm: float = 16.0, sensor_mm: float = 36.0, *, height: int | None = None):
        self.width, self.height = check_frame(width, width if height is None else height)
        self.focal_mm = float(focal_mm)
        self.sensor_mm = float(sensor_mm)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in px."""
        return self.width, self.height

    @property
    def focal_px(self) -> float:
        """The focal length in px, ``focal_mm / sensor_mm * width`` (4.4)."""
        return self.focal_mm / self.sensor_mm * self.width

    @property
    def centre(self) -> tuple[float, float]:
        """The principal point ``(cx, cy)``, the frame's centre (pixel centres at integers)."""
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view, ``2 atan(w / 2 f)`` (4.1)."""
        return float(np.rad2deg(2.0 * np.arctan(self.sensor_mm / (2.0 * self.focal_mm))))

    def matrix(self) -> np.ndarray:
        """The intrinsic matrix P of (4.4)."""
        f, (cx, cy) = self.focal_px, self.centre
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ``(x, y)`` of camera-frame rays ``(..., 3)`` (4.4)."""
        rays = np.asarray(rays, dtype=np.float64)
        z = rays[..., 2]
        cx, cy = self.centre
        return cx + self.focal_px * rays[..., 0] / z, cy + self.focal_px * rays[..., 1] / z

    def unproject(self, px, py) -> np.ndarray:
        """Map pixel coordinates to (non-normalised) directions with z = 1."""
        cx, cy = self.centre
        x = (np.asarray(px, dtype=np.float64) - cx) / self.focal_px
        y = (np.asarray(py, dtype=np.float64) - cy) / self.focal_px
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def __repr__(self):
        return f"Pinhole({self.width}, {self.focal_mm:g}, {self.sensor_mm:g}, height={self.height})"
