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

from jdr.cameras import (BlenderPolynomial, Equidistant, Equisolid, KannalaBrandt, Lens, Scaramuzza,
                         fit_blender_polynomial, lens_from_dict)
from jdr.errors import JdrInputError

__all__ = ["twin_for", "blender_camera", "MAX_FIT_RESIDUAL_PX"]

#: A twin whose polynomial misses the lens by more than this (px, anywhere in the frame) is refused.
MAX_FIT_RESIDUAL_PX = 2.0


def _centred(lens: Lens) -> tuple[Lens, list[float]]:
    """The lens's radial profile on the frame's centre (Blender's camera), and how far the centre moved."""
    width, height = lens.size
    centre = ((width - 1) / 2.0, (height - 1) / 2.0)
    shift = [centre[0] - lens.centre[0], centre[1] - lens.centre[1]]
    if isinstance(lens, KannalaBrandt):
        f = (lens.K[0, 0] + lens.K[1, 1]) / 2.0
        return KannalaBrandt([[f, 0, centre[0]], [0, f, centre[1]], [0, 0, 1]], lens.D, width, height), shift
    if isinstance(lens, Scaramuzza):
        return Scaramuzza(lens.pol, lens.invpol, centre[1], centre[0], 1.0, 0.0, 0.0, width, height), shift
    if max(abs(s) for s in shift) > 1e-9:
        return lens_from_dict(dict(lens.to_dict(), centre=list(centre))), shift
    return lens, shift


def twin_for(lens: Lens, *, sensor_mm: float = 36.0, focal_mm: float = 16.0) -> tuple[Lens, dict]:
    """The lens Blender renders for ``lens``, and a report (fit residual, centre shift, camera type).

    ``fit_residual_px`` is the polynomial's worst radial error anywhere in the
    frame (largest near the rim, where a fisheye model folds back);
    ``fit_residual_target_px`` the worst over the pixels the ``focal_mm`` pinhole
    target samples, i.e. how far the benchmark's geometry is from the centred lens.

    Raises
    ------
    JdrInputError
        Where Blender's polynomial cannot follow the lens within
        :data:`MAX_FIT_RESIDUAL_PX` (e.g. an orthographic lens near 180 deg).
    """
    centred, shift = _centred(lens)
    report = {"requested": lens.to_dict(), "centre_shift_px": [round(s, 6) for s in shift], "fit_residual_px": 0.0}
    if isinstance(centred, (Equidistant, Equisolid)) or isinstance(centred, BlenderPolynomial):
        rendered = centred
    else:
        rendered, residual = fit_blender_polynomial(centred, sensor_mm=sensor_mm)
        report["fit_residual_px"] = residual
        from jdr.maps import lens_map

        want, got = lens_map(centred, focal_mm=focal_mm), lens_map(rendered, focal_mm=focal_mm)
        both = want.mask() & got.mask()
        report["fit_residual_target_px"] = float(np.max(np.hypot(want.map_x - got.map_x, want.map_y - got.map_y)[both],
                                                        initial=0.0))
        if residual > MAX_FIT_RESIDUAL_PX:
            raise JdrInputError(f"lens {lens!r}: Blender's 4th-order lens polynomial misses it by up to "
                                f"{residual:.2f} px (limit {MAX_FIT_RESIDUAL_PX} px), where the model bends "
                                "sharply near the frame's rim; Blender cannot render this lens faithfully")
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
    """The largest off-axis angle (radians) a board centre may take along azimuth ``phi``: the lens's
    field of view, and on a frame that cuts the circle, the frame's edge along ``phi``."""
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
