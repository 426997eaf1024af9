"""Reverse maps: rectified (pinhole) pixel -> real location in the fisheye Bayer grid.

The map of thesis section 3.1, ``f: Z^2 -> R^2``, stored as two float32 arrays
``map_x, map_y`` of the rectified image's shape in the convention of ``cv2.remap``
(0-based pixel centres). Two kinds are kept (``SPEC.md`` section 2):

- ``analytic``: the exact map of the dataset's lens (the oracle geometry; the ideal
  equidistant lens unless the dataset names another), :func:`lens_map`;
- ``calibrated``: ``cv2.fisheye.initUndistortRectifyMap`` from an estimated K, D
  (the thesis's protocol, section 4.2).

HDF5 layout (``write_map`` / ``read_map``): datasets ``map_x`` and ``map_y``
(float32, H x W) and, for calibrated maps, ``K`` (3 x 3) and ``D`` (4,), at the
root or in a group named after the kind (``/analytic``, ``/calibrated``, as in a
dataset's ``calibration.h5``). Attributes on the same node: ``kind``, ``size``,
``fov_deg``, ``focal_mm``, ``sensor_mm``, and for maps built from a lens ``lens``
(its description as JSON), ``sensor_width``, ``sensor_height``, ``radius_px``,
``centre_x``, ``centre_y`` (the image circle the valid mask keeps); absent values
are not written. York's MATLAB files hold ``mapx`` and ``mapy``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .cameras import EquidistantFisheye, Lens, Pinhole, lens_from_dict
from .errors import JdrInputError
from .files import atomic_path, check_free_space

__all__ = [
    "RectificationMap",
    "analytic_map",
    "lens_map",
    "fit_focal_mm",
    "target_rays",
    "opencv_map",
    "valid_mask",
    "check_map",
    "smaller_frame",
    "read_map",
    "write_map",
    "write_known_lens_map",
    "write_map_node",
    "MAP_KINDS",
    "remap",
    "source_box",
    "source_part",
    "REMAP_REACH",
    "check_interpolation",
    "MAX_SIZE",
]

MAP_KINDS = ("analytic", "calibrated")
#: The largest side (px) ``jdr map`` and ``jdr render`` make without ``--allow-large``: a typo
#: such as ``--size 60000x60000`` would otherwise ask for tens of GiB (or days of rendering).
MAX_SIZE = 4096


@dataclass
class RectificationMap:
    """A reverse map with the metadata needed to reproduce it.

    Attributes
    ----------
    map_x, map_y : ndarray
        float32 ``H x W``: fisheye x and y of each rectified pixel.
    kind : str
        ``"analytic"``, ``"calibrated"`` or ``"unknown"`` (e.g. a York ``.mat``).
    fov_deg, focal_mm, sensor_mm : float or None
        Fisheye field of view, target pinhole focal length and sensor width.
    K, D : ndarray or None
        OpenCV fisheye intrinsics and distortion, for calibrated maps.
    lens : dict or None
        The lens the map was built from (:meth:`jdr.cameras.Lens.to_dict`).
    sensor_shape : (H, W) or None
        The fisheye frame; None: the map's own shape.
    radius_px, centre : float, (float, float) or None
        The image circle the valid mask keeps; None: the inscribed circle of the sensor.
    """

    map_x: np.ndarray
    map_y: np.ndarray
    kind: str = "unknown"
    fov_deg: float | None = None
    focal_mm: float | None = None
    sensor_mm: float | None = None
    K: np.ndarray | None = None
    D: np.ndarray | None = None
    lens: dict | None = None
    sensor_shape: tuple[int, int] | None = None
    radius_px: float | None = None
    centre: tuple[float, float] | None = None
    source: str = field(default="map", compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        """``(h, w)`` of the rectified grid."""
        return self.map_x.shape

    def mask(self, sensor_shape: tuple[int, int] | None = None) -> np.ndarray:
        """Valid rectified pixels; see :func:`valid_mask`."""
        if self.lens is not None:  # a lens map knows its circle: points it does not image are at -1
            return valid_mask(self.map_x, self.map_y, sensor_shape=sensor_shape or self.sensor_shape,
                              radius=self.radius_px if self.radius_px is not None else np.inf,
                              centre=self.centre)
        return valid_mask(self.map_x, self.map_y, sensor_shape=sensor_shape or self.sensor_shape)


def target_rays(width: int, height: int, focal_mm: float = 16.0, sensor_mm: float = 36.0) -> np.ndarray:
    """The rays ``(H, W, 3)`` of the rectified target's pixels (:class:`jdr.cameras.Pinhole`).

    :func:`lens_map` projects them through a lens.
    """
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return Pinhole(width, focal_mm, sensor_mm, height=height).unproject(u, v)


#: The widest ray (deg off the axis) that ``fit_focal_mm(balance=1)`` keeps: a pinhole cannot show 90 deg.
FIT_MAX_ANGLE_DEG = 80.0


def fit_focal_mm(lens: Lens, size: tuple[int, int] | None = None, *, balance: float = 0.0, sensor_mm: float = 36.0,
                 max_angle_deg: float = FIT_MAX_ANGLE_DEG) -> float:
    """The target pinhole's focal length (mm) that fits ``lens``'s field, as OpenCV's ``balance`` does.

    ``balance=0``: the widest view whose every pixel the lens images (the smallest focal length
    at which all of the target's border and a grid inside it project into the lens's image,
    found by bisection in log focal length); ``balance=1``: the narrowest view that keeps
    every pixel of the lens's image whose ray lies within ``max_angle_deg`` of the axis (a
    pinhole cannot hold 90 deg); between, the focal length interpolated geometrically
    (``f0^(1 - b) f1^b``), the mix of ``cv2.fisheye.estimateNewCameraMatrixForUndistortRectify``.

    Parameters
    ----------
    lens : jdr.cameras.Lens
    size : (W, H), optional
        The rectified image (default: the lens's frame).
    balance : float
        In [0, 1].
    sensor_mm : float
        The target's sensor width: the focal length is in its millimetres (4.4).
    """
    if not (np.isfinite(balance) and 0.0 <= balance <= 1.0):
        raise JdrInputError(f"--fit balance must be in [0, 1], got {balance:g}")
    width, height = lens.size if size is None else (int(size[0]), int(size[1]))
    wide = _keeping_focal_mm(lens, width, height, sensor_mm, np.deg2rad(max_angle_deg))
    narrow = _all_valid_focal_mm(lens, width, height, sensor_mm, wide)
    return float(np.exp((1.0 - balance) * np.log(narrow) + balance * np.log(min(wide, narrow))))


def _keeping_focal_mm(lens: Lens, width: int, height: int, sensor_mm: float, max_theta: float) -> float:
    """The largest focal length whose view holds every imaged lens pixel within ``max_theta`` of the axis."""
    step = max(1, min(lens.width, lens.height) // 256)
    py, px = np.mgrid[0:lens.height:step, 0:lens.width:step].astype(np.float64)
    rays = lens.unproject(px, py)
    z = rays[..., 2]
    theta = np.arccos(np.clip(z / np.linalg.norm(rays, axis=-1), -1.0, 1.0))
    keep = np.isfinite(theta) & (theta <= min(max_theta, lens.max_theta))
    if lens.radius_px is not None:
        cx, cy = lens.centre
        keep &= np.hypot(px - cx, py - cy) <= lens.radius_px
    if not keep.any():
        raise JdrInputError("the lens images no ray a pinhole view can hold")
    tx, ty = np.abs(rays[..., 0][keep] / z[keep]), np.abs(rays[..., 1][keep] / z[keep])
    with np.errstate(divide="ignore"):
        focal_px = min(np.min((width - 1) / 2.0 / tx), np.min((height - 1) / 2.0 / ty))
    return float(focal_px * sensor_mm / width)


def _all_valid_focal_mm(lens: Lens, width: int, height: int, sensor_mm: float, start: float) -> float:
    """The smallest focal length at which the target's border and an inner grid all project into the image."""
    across, down = np.linspace(0, width - 1, 64), np.linspace(0, height - 1, 64)
    grid_u, grid_v = np.meshgrid(np.linspace(0, width - 1, 16), np.linspace(0, height - 1, 16))
    u = np.concatenate([across, np.full(64, width - 1.0), across, np.zeros(64), grid_u.ravel()])
    v = np.concatenate([np.zeros(64), down, np.full(64, height - 1.0), down, grid_v.ravel()])

    def all_valid(focal_mm: float) -> bool:
        rays = Pinhole(width, focal_mm, sensor_mm, height=height).unproject(u, v)
        x, y = lens.project(rays)
        inside = np.isfinite(x) & np.isfinite(y) & (x >= 0) & (y >= 0) & (x <= lens.width - 1) & \
            (y <= lens.height - 1)
        if lens.radius_px is not None:
            cx, cy = lens.centre
            inside &= np.hypot(x - cx, y - cy) <= lens.radius_px
        return bool(inside.all())

    low, high = max(start, 1e-3), max(start, 1e-3)
    while not all_valid(high):
        high *= 2.0
        if high > 1e6:
            raise JdrInputError("no pinhole view lies wholly inside the lens's image")
    if all_valid(low):
        return low
    for _ in range(40):
        middle = np.sqrt(low * high)
        low, high = (low, middle) if all_valid(middle) else (middle, high)
    return float(high)


def lens_map(lens: Lens, size: tuple[int, int] | None = None, *, focal_mm: float = 16.0,
             sensor_mm: float = 36.0, kind: str = "analytic") -> RectificationMap:
    """The exact reverse map from any lens onto the pinhole target (thesis section 3.1, (4.1)).

    Each target pixel's ray (:class:`jdr.cameras.Pinhole`: ``f_p = focal_mm /
    sensor_mm * W``, square pixels, centre ``((W - 1) / 2, (H - 1) / 2)``) is
    projected through ``lens``; rays the lens does not image (beyond its
    ``max_theta``) map to ``(-1, -1)``, off the sensor, so the valid mask drops them.

    Parameters
    ----------
    lens : jdr.cameras.Lens
        The fisheye lens, on its frame.
    size : (W, H), optional
        The rectified image; defaults to the lens's frame.
    focal_mm, sensor_mm : float
        The target pinhole.
    kind : str
        The map's kind (``"analytic"``, or ``"calibrated"`` for an estimated lens).

    Returns
    -------
    RectificationMap
        float32 maps with the lens, its frame and its image circle recorded.
    """
    if not isinstance(lens, Lens):
        raise JdrInputError(f"lens_map wants a jdr.cameras lens, got {type(lens).__name__}")
    width, height = lens.size if size is None else (int(size[0]), int(size[1]))
    map_x, map_y = lens.project(target_rays(width, height, focal_mm, sensor_mm))
    missing = ~(np.isfinite(map_x) & np.isfinite(map_y))
    map_x[missing] = -1.0
    map_y[missing] = -1.0
    fov = getattr(lens, "fov_deg", None)
    return RectificationMap(map_x.astype(np.float32), map_y.astype(np.float32), kind=kind,
                            fov_deg=None if fov is None else float(fov), focal_mm=float(focal_mm),
                            sensor_mm=float(sensor_mm), lens=lens.to_dict(),
                            sensor_shape=(lens.height, lens.width), radius_px=lens.radius_px,
                            centre=tuple(float(c) for c in lens.centre),
                            K=getattr(lens, "K", None), D=getattr(lens, "D", None))


def analytic_map(size: int, fov_deg: float, focal_mm: float = 16.0, sensor_mm: float = 36.0,
                 *, fisheye_size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact reverse map of the ideal equidistant fisheye onto a square pinhole grid.

    ``theta = atan(|(u - c, v - c)| / f_p)``, ``(x_s, y_s) = c_f + f_f theta (cos phi, sin phi)``
    with ``f_p = focal_mm / sensor_mm * size`` and ``f_f = fisheye_size / fov``
    (thesis (4.1), (4.2); ``SPEC.md`` section 2): :func:`lens_map` of
    :class:`jdr.cameras.Equidistant`.

    Parameters
    ----------
    size : int
        Side of the square rectified image.
    fov_deg : float
        Fisheye field of view in degrees.
    focal_mm, sensor_mm : float
        Target pinhole lens and sensor width.
    fisheye_size : int, optional
        Side of the square fisheye image; defaults to ``size``.

    Returns
    -------
    map_x, map_y : ndarray
        float32 ``size x size`` arrays for ``cv2.remap``.
    """
    if not (0 < fov_deg <= 360):
        raise JdrInputError(f"fov must be in (0, 360] degrees, got {fov_deg}")
    fisheye = EquidistantFisheye(size if fisheye_size is None else fisheye_size, fov_deg)
    rmap = lens_map(fisheye, (size, size), focal_mm=focal_mm, sensor_mm=sensor_mm)
    return rmap.map_x, rmap.map_y


def opencv_map(K: np.ndarray, D: np.ndarray, size, focal_mm: float = 16.0,
               sensor_mm: float = 36.0) -> tuple[np.ndarray, np.ndarray]:
    """Reverse map from OpenCV fisheye intrinsics (thesis section 4.2).

    ``cv2.fisheye.initUndistortRectifyMap(K, D, I, P, (W, H), CV_32FC1)`` with
    ``P`` the target pinhole matrix (4.4); ``size`` is ``W`` (square) or ``(W, H)``.
    """
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    D = np.asarray(D, dtype=np.float64).reshape(-1)[:4].reshape(4, 1)
    width, height = (size, size) if np.isscalar(size) else (int(size[0]), int(size[1]))
    P = Pinhole(width, focal_mm, sensor_mm, height=height).matrix()
    map_x, map_y = cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), P, (width, height), cv2.CV_32FC1)
    return map_x, map_y


def valid_mask(map_x: np.ndarray, map_y: np.ndarray, *, sensor_shape: tuple[int, int] | None = None,
               radius: float | None = None, centre: tuple[float, float] | None = None) -> np.ndarray:
    """Rectified pixels whose mapped location lies on the sensor and in the image circle.

    Parameters
    ----------
    map_x, map_y : ndarray
        The reverse map.
    sensor_shape : (H, W), optional
        Fisheye image shape; defaults to the map's shape.
    radius : float, optional
        Image-circle radius in px around ``centre``; defaults to ``min(H, W) / 2``
        (the inscribed circle of ``SPEC.md`` section 2); ``inf`` for none.
    centre : (float, float), optional
        The circle's centre; defaults to ``((W - 1) / 2, (H - 1) / 2)``.
    """
    h, w = map_x.shape if sensor_shape is None else sensor_shape
    radius = min(h, w) / 2.0 if radius is None else radius
    cx, cy = ((w - 1) / 2.0, (h - 1) / 2.0) if centre is None else centre
    inside = (map_x >= 0) & (map_x <= w - 1) & (map_y >= 0) & (map_y <= h - 1)
    circle = np.hypot(map_x - cx, map_y - cy) <= radius
    return inside & circle


def check_map(map_x: np.ndarray, map_y: np.ndarray, sensor_shape: tuple[int, int] | None = None,
              *, source: str = "map") -> tuple[np.ndarray, np.ndarray]:
    """Validate a reverse map at an API boundary and return it as float32.

    Rejects arrays that are not 2-D, differ in shape, hold NaN or infinity, or point
    outside ``[-1, W] x [-1, H]`` of the sensor (where bilinear sampling no longer
    touches a pixel).

    Raises
    ------
    JdrInputError
        Naming ``source`` and the problem.
    """
    map_x = np.asarray(map_x)
    map_y = np.asarray(map_y)
    for values in (map_x, map_y):
        if not (np.issubdtype(values.dtype, np.floating) or np.issubdtype(values.dtype, np.integer)):
            raise JdrInputError(f"{source}: map values must be real numbers, got {values.dtype} (a complex map "
                                "would lose its imaginary part)")
    if map_x.ndim != 2 or map_y.ndim != 2:
        raise JdrInputError(f"{source}: map must be two 2-D arrays, got shapes {map_x.shape} and {map_y.shape}")
    if map_x.shape != map_y.shape:
        raise JdrInputError(f"{source}: map_x {map_x.shape} and map_y {map_y.shape} differ in shape")
    bad = ~(np.isfinite(map_x) & np.isfinite(map_y))
    if bad.any():
        raise JdrInputError(f"{source}: map holds {int(bad.sum())} NaN or infinite values")
    if sensor_shape is not None:
        h, w = sensor_shape
        outside = (map_x < -1) | (map_x > w) | (map_y < -1) | (map_y > h)
        if outside.any():
            raise JdrInputError(
                f"{source}: {int(outside.sum())} map values fall outside the {w} x {h} sensor "
                f"(x in [{map_x.min():.1f}, {map_x.max():.1f}], y in [{map_y.min():.1f}, {map_y.max():.1f}])")
    return map_x.astype(np.float32, copy=False), map_y.astype(np.float32, copy=False)


def smaller_frame(map_x: np.ndarray, map_y: np.ndarray, sensor_shape: tuple[int, int]) -> tuple[int, int] | None:
    """The ``(W, H)`` of a smaller frame a map looks made for, or None when it reads the sensor as its own.

    A map of a ``W' x H'`` frame reads around ``((W' - 1) / 2, (H' - 1) / 2)``: given a larger
    mosaic, its values (those >= 0) stay below three quarters of the sensor both ways, centred in
    its top-left part. The frame returned is twice that centre plus one. (A view aimed at the
    top-left of the circle looks the same: this is for a warning, not a refusal.)
    """
    h, w = sensor_shape
    valid = (map_x >= 0) & (map_y >= 0)
    if not valid.any():
        return None
    xs, ys = map_x[valid], map_y[valid]
    cx, cy = (float(xs.min()) + float(xs.max())) / 2, (float(ys.min()) + float(ys.max())) / 2
    if xs.max() < 0.75 * (w - 1) and ys.max() < 0.75 * (h - 1) and cx <= 0.45 * (w - 1) and cy <= 0.45 * (h - 1):
        return int(round(2 * cx + 1)), int(round(2 * cy + 1))
    return None


def _attr(node, name):
    value = node.attrs.get(name)
    if value is None:
        return None
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_map(path: str | os.PathLike, kind: str | None = None) -> RectificationMap:
    """Read a reverse map from HDF5 (``.h5``/``.hdf5``) or MATLAB (``.mat``, ``mapx``/``mapy``).

    Parameters
    ----------
    path : path-like
        The map file.
    kind : {"analytic", "calibrated"}, optional
        For an HDF5 file holding several maps in groups, which one; defaults to the
        root datasets, else ``calibrated``, else ``analytic``.

    Raises
    ------
    JdrInputError
        Missing or corrupt file, missing datasets, or inconsistent arrays.
    """
    path = Path(path)
    if path.is_dir():
        raise JdrInputError(f"{path}: is a folder, not a map file")
    if not path.is_file():
        raise JdrInputError(f"{path}: no such map file")
    suffix = path.suffix.lower()
    if suffix == ".mat":
        if kind not in (None, "unknown"):
            raise JdrInputError(f"{path}: a .mat map holds no '{kind}' map, only mapx/mapy")
        import scipy.io

        try:
            data = scipy.io.loadmat(path)
        except Exception as exc:  # scipy raises several types for corrupt files
            raise JdrInputError(f"{path}: not a readable MATLAB file ({exc.__class__.__name__})") from None
        if "mapx" not in data or "mapy" not in data:
            raise JdrInputError(f"{path}: MATLAB file lacks 'mapx' and 'mapy'")
        map_x, map_y = check_map(data["mapx"], data["mapy"], source=str(path))
        return RectificationMap(map_x, map_y, kind="unknown", source=str(path))
    if suffix not in (".h5", ".hdf5"):
        raise JdrInputError(f"{path}: unknown map format '{path.suffix}' (want .h5 or .mat)")
    import h5py

    try:
        handle = h5py.File(path, "r")
    except OSError:
        raise JdrInputError(f"{path}: not a readable HDF5 file") from None
    try:
        with handle:
            return _read_map_node(handle, path, kind)
    except JdrInputError:
        raise
    except Exception as exc:  # corrupt chunks, wrong object types: h5py raises many kinds
        raise JdrInputError(f"{path}: damaged or malformed map ({type(exc).__name__}: {exc})") from None


def _read_map_node(handle, path: Path, kind: str | None) -> RectificationMap:
    import h5py

    if kind is not None:
        if kind not in handle:
            if "map_x" in handle and _attr(handle, "kind") == kind:
                node = handle
            else:
                raise JdrInputError(f"{path}: no '{kind}' map in this file")
        else:
            node = handle[kind]
    elif "map_x" in handle:
        node = handle
    else:
        node = next((handle[k] for k in ("calibrated", "analytic") if k in handle), None)
        if node is None:
            raise JdrInputError(f"{path}: HDF5 file holds no map (no 'map_x' dataset)")
    if not isinstance(node, h5py.Group):
        raise JdrInputError(f"{path}: '{node.name}' is not a group holding map_x and map_y")
    if "map_x" not in node or "map_y" not in node:
        raise JdrInputError(f"{path}: '{node.name}' lacks 'map_x' and 'map_y'")
    for name in ("map_x", "map_y", "K", "D"):
        if name in node and not isinstance(node[name], h5py.Dataset):
            raise JdrInputError(f"{path}: '{node.name.rstrip('/')}/{name}' is not a dataset")
    map_x, map_y = check_map(node["map_x"][()], node["map_y"][()], source=str(path))
    lens = _attr(node, "lens")
    if lens is not None:
        try:
            lens = json.loads(lens)
            lens_from_dict(lens)
        except (ValueError, JdrInputError) as exc:
            raise JdrInputError(f"{path}: '{node.name}' has a damaged lens description ({exc})") from None
    sensor = (_attr(node, "sensor_height"), _attr(node, "sensor_width"))
    centre = (_attr(node, "centre_x"), _attr(node, "centre_y"))
    return RectificationMap(
        map_x, map_y,
        kind=_attr(node, "kind") or (node.name.strip("/") or "unknown"),
        fov_deg=_attr(node, "fov_deg"),
        focal_mm=_attr(node, "focal_mm"),
        sensor_mm=_attr(node, "sensor_mm"),
        K=node["K"][()] if "K" in node else None,
        D=node["D"][()] if "D" in node else None,
        lens=lens,
        sensor_shape=None if None in sensor else (int(sensor[0]), int(sensor[1])),
        radius_px=_attr(node, "radius_px"),
        centre=None if None in centre else (float(centre[0]), float(centre[1])),
        source=str(path),
    )


def write_map_node(node, rmap: RectificationMap) -> None:
    """Write one map into an open HDF5 group or file (the layout of the module docstring)."""
    node.create_dataset("map_x", data=np.asarray(rmap.map_x, np.float32), compression="gzip")
    node.create_dataset("map_y", data=np.asarray(rmap.map_y, np.float32), compression="gzip")
    if rmap.K is not None:
        node.create_dataset("K", data=np.asarray(rmap.K, np.float64))
    if rmap.D is not None:
        node.create_dataset("D", data=np.asarray(rmap.D, np.float64).reshape(-1))
    node.attrs["kind"] = rmap.kind
    node.attrs["size"] = int(rmap.map_x.shape[1])
    if rmap.map_x.shape[0] != rmap.map_x.shape[1]:  # square maps keep the attributes they always had
        node.attrs["height"] = int(rmap.map_x.shape[0])
    for name in ("fov_deg", "focal_mm", "sensor_mm", "radius_px"):
        value = getattr(rmap, name)
        if value is not None:
            node.attrs[name] = float(value)
    if rmap.lens is not None:
        node.attrs["lens"] = json.dumps(rmap.lens, sort_keys=True)
    if rmap.sensor_shape is not None:
        node.attrs["sensor_height"], node.attrs["sensor_width"] = (int(v) for v in rmap.sensor_shape)
    if rmap.centre is not None:
        node.attrs["centre_x"], node.attrs["centre_y"] = (float(v) for v in rmap.centre)


def write_known_lens_map(path: str | os.PathLike, rmap: RectificationMap) -> Path:
    """The exact map of a known lens as a calibration file: ``analytic``, and the same map as ``calibrated``.

    Nothing was calibrated (a render without chessboards, photos warped through a given lens), so
    readers that ask for the calibrated map (``jdr bench``, the loader) get the exact one.
    """
    from dataclasses import replace

    return write_map(path, rmap, replace(rmap, kind="calibrated"))


def write_map(path: str | os.PathLike, *maps: RectificationMap, grouped: bool | None = None) -> Path:
    """Write one or more maps to HDF5 (atomically) or one map to ``.mat``.

    One map goes to the root unless ``grouped``; several maps go to groups named
    after their kinds (``/analytic``, ``/calibrated``).
    """
    path = Path(path)
    if not maps:
        raise JdrInputError(f"{path}: no map to write")
    if path.suffix.lower() == ".mat":
        if len(maps) != 1:
            raise JdrInputError(f"{path}: a .mat file holds one map")
        import scipy.io

        with atomic_path(path) as tmp:
            scipy.io.savemat(tmp, {"mapx": maps[0].map_x, "mapy": maps[0].map_y})
        return path
    import h5py

    grouped = len(maps) > 1 if grouped is None else grouped
    check_free_space(path, sum(m.map_x.nbytes + m.map_y.nbytes for m in maps))
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as handle:
            if not grouped:
                write_map_node(handle, maps[0])
            else:
                for rmap in maps:
                    write_map_node(handle.create_group(rmap.kind), rmap)
    return path


_INTERPOLATION = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC,
                  "lanczos": cv2.INTER_LANCZOS4}


def check_interpolation(name) -> str:
    """Return ``name`` if it is a :func:`remap` interpolation, else raise :class:`JdrInputError`."""
    if not isinstance(name, str) or name not in _INTERPOLATION:
        raise JdrInputError(f"unknown interpolation {name!r} (known: {', '.join(_INTERPOLATION)})")
    return name


def source_box(map_x: np.ndarray, map_y: np.ndarray, shape: tuple[int, int], *, margin: int,
               align: int = 2) -> tuple[slice, slice]:
    """The part of a ``shape`` source image that a remap through the map reads, widened by ``margin`` px.

    The smallest box holding every finite map location, ``margin`` pixels more on
    each side, cut to the image; its origin is a multiple of ``align`` (2 keeps a
    Bayer pattern's phase). A filter that reaches at most ``margin`` pixels, run on
    the box and remapped through the map less the box's origin, gives what it gives
    on the whole image: a fisheye to pinhole map typically reads 40 % of the fisheye.
    The whole image where no location is finite.

    >>> source_box(np.array([[10.5, 20.0]]), np.array([[30.0, 31.2]]), (100, 100), margin=4)
    (slice(26, 37, None), slice(6, 25, None))
    """
    h, w = shape
    finite = np.isfinite(map_x) & np.isfinite(map_y)
    if not finite.any():
        return slice(0, h), slice(0, w)
    xs, ys = map_x[finite], map_y[finite]

    def span(low: float, high: float, size: int) -> slice:
        start = max(0, int(np.floor(low)) - margin)
        return slice(start - start % align, min(size, max(0, int(np.ceil(high)) + margin + 1)))

    return span(float(ys.min()), float(ys.max()), h), span(float(xs.min()), float(xs.max()), w)


#: How far (px) :func:`remap` reads from a location, at its widest interpolation (Lanczos: 8 x 8 taps).
REMAP_REACH = 4


def source_part(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, margin: int, align: int = 2):
    """``image`` cut to its :func:`source_box` and the map moved onto the cut: ``(part, map_x, map_y)``.

    A method whose steps before the remap reach at most ``margin - REMAP_REACH`` pixels
    gives on the part what it gives on the whole image (the moved locations are exact in
    float32: an integer less). ``align``, the multiple of the part's origin and sides, keeps a
    Bayer phase (2), or the cells of a network that packs 2 x 2 blocks of the half-resolution
    sub-images (4).
    The arrays themselves where the box is the whole image.

    >>> part, mx, my = source_part(np.zeros((100, 100)), np.array([[10.5]]), np.array([[30.0]]), margin=4)
    >>> part.shape, float(mx[0, 0]), float(my[0, 0])
    ((10, 10), 4.5, 4.0)
    """
    rows, cols = source_box(map_x, map_y, image.shape[:2], margin=margin, align=align)
    # its sides too a multiple of align where the image allows (a network that packs 2 x 2 cells wants even sides)
    rows, cols = (slice(part.start, min(size, part.start + -(-(part.stop - part.start) // align) * align))
                  for part, size in zip((rows, cols), image.shape[:2]))
    if rows.stop - rows.start == image.shape[0] and cols.stop - cols.start == image.shape[1]:
        return image, map_x, map_y
    return (np.ascontiguousarray(image[rows, cols]), np.subtract(map_x, cols.start, dtype=np.float32),
            np.subtract(map_y, rows.start, dtype=np.float32))


def remap(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, interpolation: str = "linear") -> np.ndarray:
    """Resample ``image`` at the map's locations (the rectification step), zero outside.

    Parameters
    ----------
    image : ndarray
        ``H x W`` or ``H x W x C`` float image.
    map_x, map_y : ndarray
        Reverse map (cv2.remap convention).
    interpolation : {"nearest", "linear", "cubic", "lanczos"}
    """
    check_interpolation(interpolation)
    return cv2.remap(np.ascontiguousarray(image, dtype=np.float32), map_x, map_y, _INTERPOLATION[interpolation],
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
