"""Synthetic fisheye/pinhole pairs rendered in code from a textured plane.

Used by ``make demo`` until a Blender dataset exists, and by the tests. A
texture lies on the plane ``z = 1`` in front of the camera, spanning a little more
than the pinhole's field of view; both cameras integrate the plane over each
pixel's square footprint (``supersample`` x ``supersample`` samples, a box filter
like the Blender renders of ``SPEC.md`` section 2). Fisheye rays that miss the
texture (including everything at theta >= 90 deg) see black.
"""

from __future__ import annotations

import cv2
import numpy as np

from .cameras import EquidistantFisheye, Pinhole
from .maps import RectificationMap, analytic_map

__all__ = ["TEXTURES", "texture", "render_plane", "synthetic_pair"]

TEXTURES = ("astronaut", "chelsea", "coffee", "rocket", "immunohistochemistry", "smooth")


def texture(name: str = "astronaut", size: int = 512) -> np.ndarray:
    """A float RGB texture: a picture shipped with scikit-image, or ``smooth`` (band-limited)."""
    if name == "smooth":
        y, x = np.mgrid[0:size, 0:size] / size
        return np.stack([0.5 + 0.4 * np.sin(2 * np.pi * (1.5 * x + 0.5 * y)),
                         0.5 + 0.4 * np.cos(2 * np.pi * (1.0 * y - 0.7 * x)),
                         0.5 + 0.3 * np.sin(2 * np.pi * (x * y * 2.0))], axis=-1).astype(np.float32)
    import skimage.data

    if name not in TEXTURES:
        raise ValueError(f"unknown texture '{name}' (known: {', '.join(TEXTURES)})")
    image = getattr(skimage.data, name)()
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=-1)
    side = min(image.shape[:2])
    image = image[:side, :side, :3]
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def render_plane(camera, tex: np.ndarray, half_extent: float, supersample: int = 4) -> np.ndarray:
    """Render the textured plane ``z = 1``, ``|x|, |y| <= half_extent``, through ``camera`` (any frame)."""
    width, height = camera.width, camera.height
    t = tex.shape[0]
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    acc = np.zeros((height, width, 3), np.float64)
    for dy in offsets:
        for dx in offsets:
            rays = camera.unproject(u + dx, v + dy)
            z = rays[..., 2]
            ahead = z > 1e-9
            with np.errstate(divide="ignore", invalid="ignore"):
                px = np.where(ahead, rays[..., 0] / z, np.inf)
                py = np.where(ahead, rays[..., 1] / z, np.inf)
            # Plane coordinate -> texture pixel centre.
            tx = (px / half_extent + 1.0) * t / 2.0 - 0.5
            ty = (py / half_extent + 1.0) * t / 2.0 - 0.5
            tx = np.where(np.isfinite(tx), tx, -10).astype(np.float32)
            ty = np.where(np.isfinite(ty), ty, -10).astype(np.float32)
            acc += cv2.remap(tex, tx, ty, cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.clip(acc / supersample**2, 0.0, 1.0).astype(np.float32)


def synthetic_pair(size: int = 256, fov_deg: float = 180.0, *, texture_name: str = "astronaut",
                   supersample: int = 4, focal_mm: float = 16.0, sensor_mm: float = 36.0):
    """Render a paired fisheye and pinhole view of a textured plane.

    Returns
    -------
    fisheye, pinhole : ndarray
        float32 ``size x size x 3`` images in [0, 1].
    rmap : RectificationMap
        The analytic map between them.
    """
    pinhole_cam = Pinhole(size, focal_mm, sensor_mm)
    fisheye_cam = EquidistantFisheye(size, fov_deg)
    half_extent = 1.05 * (size / 2.0) / pinhole_cam.focal_px
    tex = texture(texture_name, 2 * size)
    fisheye = render_plane(fisheye_cam, tex, half_extent, supersample)
    pinhole = render_plane(pinhole_cam, tex, half_extent, supersample)
    map_x, map_y = analytic_map(size, fov_deg, focal_mm, sensor_mm)
    return fisheye, pinhole, RectificationMap(map_x, map_y, kind="analytic", fov_deg=fov_deg,
                                              focal_mm=focal_mm, sensor_mm=sensor_mm, source="synthetic")
