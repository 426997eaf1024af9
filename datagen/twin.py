"""Lens twins: the Blender camera that renders through a given lens (``jdr render --lens``).

Cycles has three fisheye cameras that matter here (measured with bpy 5.3 on a
96 x 64 frame, see :mod:`jdr.cameras.blender`):

- ``FISHEYE_EQUIDISTANT``: exact for square frames; on others it fills the
  frame with an *ellipse*, so non-square equidistant twins use the polynomial;
- ``FISHEYE_EQUISOLID``: ``r = 2 lens sin(theta / 2)`` in mm on the sensor,
  round on any frame, clipped at ``fisheye_fov``: exact;
- ``FISHEYE_LENS_POLYNOMIAL``: ``theta = -(k0 + k1 r + ... + k4 r^4)``, r in mm:
  exact for itself and for the equidistant lens (``k1 = -fov / sensor``); other
  lenses (stereographic, orthographic, Kannala-Brandt, Scaramuzza) get the
  least-squares polynomial (:func:`jdr.cameras.fit_blender_polynomial`), whose
  worst radial error in px is reported.

Blender's lens is centred with square pixels. A calibration's principal point
and its fx / fy differ slightly from that; its twin is the same radial profile
centred on the frame (mean focal length, no skew, no affine term), and the
shift of the centre is reported. The dataset's analytic map is the exact map of
the lens that was rendered (:func:`twin_for`'s first result), so geometry tests
hold to render precision; the requested lens is kept in the manifest beside it.
"""

from __future__ import annotations

import math

import numpy as np

from jdr.cameras import (
    BlenderPolynomial,
    Equidistant,
    Equisolid,
    KannalaBrandt,
    Lens,
    Scaramuzza,
    fit_blender_polynomial,
    lens_from_dict,
)
from jdr.errors import JdrInputError

__all__ = ["twin_for", "blender_camera", "master_plan", "resample_master", "MAX_FIT_RESIDUAL_PX",
           "EXACT_RESIDUAL_PX", "MASTER_DENSITY", "MASTER_SUBSAMPLES", "MAX_MASTER_SIZE"]

#: Kept for the record of older datasets: polynomial twins were refused beyond this (px); such lenses
#: now render through a master view.
MAX_FIT_RESIDUAL_PX = 2.0
#: A polynomial twin renders directly only when it misses the (centred, square-pixel) lens by at most
#: this anywhere in the frame; every other lens renders through an equidistant master.
EXACT_RESIDUAL_PX = 0.1
#: Master pixels per target pixel, each way, where the lens packs the most pixels per radian.
MASTER_DENSITY = 2.0
#: Points per axis of a target pixel's square averaged from the master (a box filter of width 1).
MASTER_SUBSAMPLES = 3
#: The largest master side (px) a frame may ask for.
MAX_MASTER_SIZE = 8192


def off_axis_angle(rays: np.ndarray) -> np.ndarray:
    """The angle (radians) of each ray ``(..., 3)`` from the optical axis; NaN for a NaN ray."""
    with np.errstate(invalid="ignore"):
        return np.arccos(np.clip(rays[..., 2] / np.linalg.norm(rays, axis=-1), -1, 1))


def _rays(theta, phi):
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)


def master_plan(lens: Lens, *, density: float | None = None) -> dict:
    """The equidistant master view that renders ``lens`` exactly: its side, field of view and sample scale.

    The field of view covers every ray the frame images (plus 2 deg); the side
    gives at least ``density`` master pixels per target pixel along and across
    the radius wherever the lens images inside its frame. ``sample_scale`` is
    the target's pixel count over the master's, so that samples per pixel times
    it keeps the rays per target pixel.
    """
    density = MASTER_DENSITY if density is None else float(density)
    width, height = lens.size
    v, u = np.mgrid[0:height:2, 0:width:2].astype(np.float64)
    theta = off_axis_angle(lens.unproject(u, v))
    theta = theta[np.isfinite(theta) & (theta <= lens.max_theta + 1e-9)]
    theta_max = float(min(theta.max(), lens.max_theta))
    fov_deg = min(360.0, math.degrees(2 * theta_max) + 2.0)
    grid_theta, grid_phi = np.meshgrid(np.linspace(0.02, theta_max - 1e-4, 90), np.linspace(0, 2 * np.pi, 96,
                                                                                          endpoint=False))
    step = 1e-4
    x0, y0 = lens.project(_rays(grid_theta, grid_phi))
    xr, yr = lens.project(_rays(grid_theta + step, grid_phi))
    xt, yt = lens.project(_rays(grid_theta, grid_phi + step))
    inside = (np.isfinite(x0) & (x0 >= -0.5) & (x0 <= width - 0.5) & (y0 >= -0.5) & (y0 <= height - 0.5)
              & np.isfinite(xr) & np.isfinite(xt))
    # px per radian along the radius, and across it per radian of theta (the master's equidistant lens
    # has f along and f theta / sin(theta) across, i.e. f per radian of theta both ways)
    radial = np.hypot(xr - x0, yr - y0) / step
    across = np.hypot(xt - x0, yt - y0) / (step * grid_theta)
    per_radian = float(np.max(np.maximum(radial, across)[inside]))
    side = int(math.ceil(density * per_radian * math.radians(fov_deg) / 2.0)) * 2
    if side > MAX_MASTER_SIZE:
        raise JdrInputError(f"lens {lens!r}: an exact render needs a {side} x {side} px master view "
                            f"(limit {MAX_MASTER_SIZE}); render a smaller frame")
    return {"size": side, "fov_deg": round(fov_deg, 6), "subsamples": int(math.ceil(MASTER_SUBSAMPLES * density / 2)),
            "sample_scale": width * height / side**2}


def resample_master(master: np.ndarray, lens: Lens, fov_deg: float, *,
                    subsamples: int = MASTER_SUBSAMPLES) -> np.ndarray:
    """The view of ``lens`` from an equidistant master render ``(S, S, C)`` of ``fov_deg``: float32 ``(H, W, C)``.

    Each pixel is the mean of ``subsamples`` x ``subsamples`` points of its
    square, each unprojected by ``lens``, projected into the master
    (:class:`jdr.cameras.Equidistant`, Cycles' ``FISHEYE_EQUIDISTANT``) and read
    bilinearly; points ``lens`` does not image are black, as in a render.
    """
    import cv2

    side = master.shape[0]
    if master.ndim != 3 or master.shape[1] != side:
        raise ValueError(f"a master view is square (S, S, C), got {master.shape}")
    width, height = lens.size
    master_lens = Equidistant(side, side, fov_deg)
    source = np.ascontiguousarray(master, dtype=np.float32)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    total = np.zeros((height, width, master.shape[2]), np.float64)
    offsets = (np.arange(subsamples) + 0.5) / subsamples - 0.5
    for dy in offsets:
        for dx in offsets:
            rays = lens.unproject(u + dx, v + dy)
            with np.errstate(invalid="ignore"):
                mx, my = master_lens.project(rays)
                dark = ~(np.isfinite(mx) & np.isfinite(my) & (off_axis_angle(rays) <= lens.max_theta))
            mx[dark], my[dark] = -10.0, -10.0
            # bilinear: a bicubic or Lanczos read scored 0.45-0.6 dB lower against a 128 spp reference
            sample = cv2.remap(source, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            total += sample.reshape(total.shape)
    return (total / subsamples**2).astype(np.float32)


def _centred(lens: Lens) -> tuple[Lens, list[float]]:
    """The lens's radial profile on the frame's centre (Blender's camera), and how far the centre moved."""
    width, height = lens.size
    centre = ((width - 1) / 2.0, (height - 1) / 2.0)
    shift = [centre[0] - lens.centre[0], centre[1] - lens.centre[1]]
    if isinstance(lens, KannalaBrandt):
        f = (lens.K[0, 0] + lens.K[1, 1]) / 2.0
        return KannalaBrandt([[f, 0, centre[0]], [0, f, centre[1]], [0, 0, 1]], lens.D, width, height,
                             fov_deg=lens.fov_deg), shift
    if isinstance(lens, Scaramuzza):
        return Scaramuzza(lens.pol, lens.invpol, centre[1], centre[0], 1.0, 0.0, 0.0, width, height), shift
    if max(abs(s) for s in shift) > 1e-9:
        return lens_from_dict(dict(lens.to_dict(), centre=list(centre))), shift
    return lens, shift


def twin_for(lens: Lens, *, sensor_mm: float = 36.0, focal_mm: float = 16.0,
             resampled: bool = False) -> tuple[Lens, dict]:
    """The lens the dataset renders for ``lens``, and a report (camera type, fit residual, centre shift).

    A lens a Blender camera renders exactly (equidistant, equisolid, a
    polynomial; or one the fitted polynomial follows within
    :data:`EXACT_RESIDUAL_PX`, centred with square pixels) renders directly:
    ``fit_residual_px`` is the polynomial's worst radial error anywhere in the
    frame, ``fit_residual_target_px`` the worst over the pixels the ``focal_mm``
    pinhole target samples. Every other lens (or any, with ``resampled``) is
    returned itself with ``camera = RESAMPLED_EQUIDISTANT`` and its
    :func:`master_plan` under ``master``; ``polynomial_residual_px`` says how far
    the polynomial would have missed.

    Raises
    ------
    JdrInputError
        Where the master view would exceed :data:`MAX_MASTER_SIZE`.
    """
    centred, shift = _centred(lens)
    report = {"requested": lens.to_dict(), "centre_shift_px": [round(s, 6) for s in shift], "fit_residual_px": 0.0}
    moved = max(abs(s) for s in shift) > 1e-9 or (isinstance(lens, KannalaBrandt) and lens.K[0, 0] != lens.K[1, 1])
    if isinstance(centred, (Equidistant, Equisolid)) or isinstance(centred, BlenderPolynomial):
        rendered, residual = centred, 0.0
    else:
        rendered, residual = fit_blender_polynomial(centred, sensor_mm=sensor_mm)
    if resampled or moved or residual > EXACT_RESIDUAL_PX:
        # no Blender camera is this lens: render an equidistant master and resample it through the lens
        plan = master_plan(lens)
        report.update(camera="RESAMPLED_EQUIDISTANT", master=plan, centre_shift_px=[0.0, 0.0],
                      polynomial_residual_px=round(float(residual), 6), fit_residual_px=0.0)
        return lens, report
    report["fit_residual_px"] = residual
    if rendered is not centred:
        from jdr.maps import lens_map

        want, got = lens_map(centred, focal_mm=focal_mm), lens_map(rendered, focal_mm=focal_mm)
        both = want.mask() & got.mask()
        report["fit_residual_target_px"] = float(np.max(np.hypot(want.map_x - got.map_x, want.map_y - got.map_y)[both],
                                                        initial=0.0))
    report["camera"] = blender_camera(rendered, sensor_mm=sensor_mm)["panorama_type"]
    return rendered, report


def blender_camera(lens: Lens | dict | None, *, fov_deg: float = 180.0, sensor_mm: float = 36.0) -> dict:
    """The Blender camera-data settings (``bpy.types.Camera`` attributes) that render ``lens``.

    ``None`` is the ideal equidistant lens of ``fov_deg`` on a square frame,
    Blender's ``FISHEYE_EQUIDISTANT`` (the datasets rendered before lenses had
    names). Angles in radians, lengths in mm, as bpy wants them.
    """
    if lens is None:
        return {"type": "PANO", "panorama_type": "FISHEYE_EQUIDISTANT", "fisheye_fov": math.radians(fov_deg),
                "sensor_fit": "HORIZONTAL"}
    if isinstance(lens, dict):
        lens = lens_from_dict(lens)
    width, height = lens.size
    settings = {"type": "PANO", "sensor_fit": "HORIZONTAL", "sensor_width": float(sensor_mm)}
    if isinstance(lens, Equidistant) and width == height:
        return dict(settings, panorama_type="FISHEYE_EQUIDISTANT", fisheye_fov=math.radians(lens.fov_deg))
    if isinstance(lens, Equidistant):
        lens = BlenderPolynomial([0.0, -math.radians(lens.fov_deg) / sensor_mm, 0, 0, 0], width, height,
                                 sensor_mm=sensor_mm, fov_deg=lens.fov_deg)
    if isinstance(lens, Equisolid):
        return dict(settings, panorama_type="FISHEYE_EQUISOLID", fisheye_fov=math.radians(lens.fov_deg),
                    fisheye_lens=lens.focal_px * sensor_mm / width)
    if isinstance(lens, BlenderPolynomial):
        if abs(lens.sensor_mm - sensor_mm) > 1e-9:
            raise JdrInputError(f"{lens!r}: made for a {lens.sensor_mm:g} mm sensor, the render's is {sensor_mm:g} mm")
        k = [float(v) for v in lens.coefficients]
        return dict(settings, panorama_type="FISHEYE_LENS_POLYNOMIAL", fisheye_fov=math.radians(lens.fov_deg),
                    **{f"fisheye_polynomial_k{i}": k[i] for i in range(5)})
    raise JdrInputError(f"{lens!r}: Blender renders this lens only through its polynomial twin (datagen.twin.twin_for)")


def max_off_axis(lens: Lens | None, fov_deg: float, phi: float) -> float:
    """The largest off-axis angle (radians) a board centre may take along azimuth ``phi``.

    The lens's field of view, and on a frame that cuts the circle, the frame's edge along ``phi``.
    """
    if lens is None:
        return math.radians(fov_deg) / 2.0
    cx, cy = lens.centre
    width, height = lens.size
    c, s = math.cos(phi), math.sin(phi)
    reach = min((width - 1 - cx) / c if c > 1e-12 else (-cx / c if c < -1e-12 else np.inf),
                (height - 1 - cy) / s if s > 1e-12 else (-cy / s if s < -1e-12 else np.inf))
    ray = lens.unproject(cx + reach * c, cy + reach * s)
    edge = math.atan2(math.hypot(float(ray[0]), float(ray[1])), float(ray[2]))
    return min(lens.max_theta, edge)
