"""The lens interface shared by every fisheye model, and the radial machinery most of them use."""

from __future__ import annotations

import numpy as np

from ..errors import JdrInputError

__all__ = ["Lens", "RadialLens", "check_frame", "scale_centre"]


def check_frame(width, height) -> tuple[int, int]:
    """``(width, height)`` as positive ints, or :class:`JdrInputError`."""
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError):
        raise JdrInputError(f"frame size must be two integers, got {width!r} x {height!r}") from None
    if w != width or h != height or w < 2 or h < 2:
        raise JdrInputError(f"frame size must be at least 2 x 2 whole pixels, got {width} x {height}")
    return w, h


def scale_centre(c: float, scale: float) -> float:
    """A 0-based pixel-centre coordinate after resizing the frame by ``scale``.

    Pixel ``k`` covers ``[k - 1/2, k + 1/2]``, so edges, not centres, scale:
    ``c' = (c + 1/2) s - 1/2`` (the centre ``(W - 1) / 2`` stays the centre).
    """
    return (c + 0.5) * scale - 0.5


class Lens:
    """A central camera that maps camera-frame rays to fisheye pixels and back.

    Conventions (``SPEC.md`` sections 2 and 7): camera axes x right, y down, z
    forward (OpenCV); pixels in 0-based pixel-centre coordinates (``cv2.remap``);
    a frame of ``width x height`` px.

    Subclasses implement :meth:`project` and :meth:`unproject`, set ``width``,
    ``height`` and :attr:`max_theta` (the largest off-axis angle the lens
    images), and describe themselves with :meth:`to_dict` so that a map or a
    manifest can record the lens it came from.
    """

    width: int
    height: int
    model: str = "lens"

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` of the frame in pixels."""
        return self.width, self.height

    @property
    def centre(self) -> tuple[float, float]:
        """Principal point ``(cx, cy)`` in pixels."""
        raise NotImplementedError

    @property
    def max_theta(self) -> float:
        """The largest angle from the optical axis (radians) that reaches the sensor through this lens."""
        raise NotImplementedError

    @property
    def radius_px(self) -> float | None:
        """Radius of the image circle around :attr:`centre`, or None where the lens has no circle edge."""
        return None

    def project(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame directions ``(..., 3)`` to pixel coordinates ``(x, y)``.

        Rays beyond :attr:`max_theta` give NaN: the lens does not image them.
        """
        raise NotImplementedError

    def unproject(self, px, py) -> np.ndarray:
        """Pixel coordinates to unit camera-frame directions ``(..., 3)``."""
        raise NotImplementedError

    def scaled(self, width: int, height: int) -> "Lens":
        """The same lens on a frame resized to ``width x height`` (same aspect ratio)."""
        raise NotImplementedError

    def to_dict(self) -> dict:
        """A JSON-serialisable description: ``model`` and the parameters that rebuild the lens."""
        raise NotImplementedError

    def _check_scale(self, width, height) -> tuple[float, float]:
        """Scale factors ``(sx, sy)`` to ``width x height``; refused where the aspect ratio differs by a pixel."""
        width, height = check_frame(width, height)
        sx, sy = width / self.width, height / self.height
        if abs(width - self.width * sy) >= 1 or abs(height - self.height * sx) >= 1:
            raise JdrInputError(
                f"a {self.width} x {self.height} lens cannot be scaled to {width} x {height}: "
                f"the aspect ratio differs ({self.width / self.height:.4f} vs {width / height:.4f})")
        return sx, sy


def _angles(rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rays = np.asarray(rays, dtype=np.float64)
    if rays.shape[-1:] != (3,):
        raise JdrInputError(f"rays must have shape (..., 3), got {rays.shape}")
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    lateral = np.hypot(x, y)
    return x, y, lateral, np.arctan2(lateral, z)


class RadialLens(Lens):
    """A lens with square pixels whose image radius depends on the off-axis angle only.

    ``r = R(theta)`` around the centre, along the ray's azimuth (Kannala and Brandt 2006, section 2). Subclasses
    give ``R`` (:meth:`radius_of`) and its inverse (:meth:`theta_of`).
    """

    def radius_of(self, theta: np.ndarray) -> np.ndarray:
        """The image radius ``R(theta)`` in px of rays ``theta`` rad off the axis."""
        raise NotImplementedError

    def theta_of(self, radius: np.ndarray) -> np.ndarray:
        """The off-axis angle in rad of rays imaged at ``radius`` px from the centre, ``R^-1``."""
        raise NotImplementedError

    def project(self, rays):
        x, y, lateral, theta = _angles(rays)
        cx, cy = self.centre
        with np.errstate(invalid="ignore"):
            radius = np.where(theta <= self.max_theta + 1e-12, self.radius_of(np.minimum(theta, self.max_theta)),
                              np.nan)
            scale = np.divide(radius, lateral, out=np.zeros_like(radius), where=lateral > 0)
        scale = np.where(np.isnan(radius), np.nan, scale)
        return cx + scale * x, cy + scale * y

    def unproject(self, px, py):
        cx, cy = self.centre
        dx = np.asarray(px, dtype=np.float64) - cx
        dy = np.asarray(py, dtype=np.float64) - cy
        radius = np.hypot(dx, dy)
        theta = self.theta_of(radius)
        s = np.divide(np.sin(theta), radius, out=np.zeros_like(radius), where=radius > 0)
        # at the centre itself the direction is the axis; a k0 != 0 polynomial gives theta != 0 there
        return np.stack([s * dx, s * dy, np.cos(theta)], axis=-1)


def newton_inverse(function, derivative, target: np.ndarray, start: np.ndarray, *, iterations: int = 30,
                   low: float = 0.0, high: float = np.inf) -> np.ndarray:
    """Solve ``function(t) = target`` elementwise by Newton's method from ``start``, kept in ``[low, high]``.

    The models here are monotone on their domain, so a few steps reach float64
    precision; the loop runs over iterations, not pixels.
    """
    t = np.clip(np.asarray(start, dtype=np.float64), low, high)
    for _ in range(iterations):
        slope = derivative(t)
        step = np.divide(function(t) - target, slope, out=np.zeros_like(t), where=np.abs(slope) > 1e-300)
        t = np.clip(t - step, low, high)
        if np.all(np.abs(step) <= 1e-13 * np.maximum(1.0, np.abs(t))):
            break
    return t
