"""Lens specifications and calibration files: the ``--lens`` grammar, OpenCV / Kalibr / OCamCalib files.

Grammar (``jdr map --lens``, ``jdr render --lens``)::

    equidistant | equisolid | stereographic | orthographic   (with --fov, default 180)
    polynomial:k0,k1,k2,k3,k4                               (Blender's coefficients; --fov clips)
    kb:FILE                                                 (Kannala-Brandt: OpenCV or Kalibr file)
    ocam:FILE                                               (OCamCalib calib_results.txt)

Files: an OpenCV FileStorage YAML or XML (``camera_matrix``,
``distortion_coefficients``, ``image_width``, ``image_height``: what OpenCV's
calibration sample and ``cv2.FileStorage`` write; also the ROS
``camera_info`` YAML), a Kalibr camchain YAML (``camera_model: pinhole``,
``distortion_model: equidistant``), or an OCamCalib ``calib_results.txt``. A
calibration made at another resolution is scaled to the requested size when the
aspect ratio is the same.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..errors import JdrInputError
from ._base import Lens
from .blender import BlenderPolynomial
from .classical import CLASSICAL_MODELS
from .kannala2006 import KannalaBrandt
from .scaramuzza2006 import Scaramuzza

__all__ = ["parse_size", "parse_lens", "read_calibration", "write_opencv_yaml", "lens_from_dict", "LENS_GRAMMAR"]

LENS_GRAMMAR = ("equidistant | equisolid | stereographic | orthographic | polynomial:k0,k1,k2,k3,k4 | kb:FILE | "
                "ocam:FILE")


def parse_size(text, *, even: bool = True) -> tuple[int, int]:
    """``"WxH"`` (or one number for a square) to ``(W, H)``; ``even``: both even (a Bayer mosaic)."""
    if isinstance(text, (tuple, list)) and len(text) == 2:
        text = f"{text[0]}x{text[1]}"
    match = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+))?\s*", str(text))
    if not match:
        raise JdrInputError(f"size must be WxH in pixels (e.g. 640x480), got '{text}'")
    width = int(match.group(1))
    height = int(match.group(2) or width)
    if even and (width < 2 or height < 2 or width % 2 or height % 2):
        raise JdrInputError(f"size must be even and at least 2 x 2 (a Bayer mosaic), got {width} x {height}")
    return width, height


def parse_lens(spec: str, size: tuple[int, int] | None = None, *, fov_deg: float | None = None,
               sensor_mm: float = 36.0) -> Lens:
    """The lens named by ``spec`` (module docstring) on a ``size = (W, H)`` frame.

    ``size`` may be omitted for ``kb:`` and ``ocam:`` files (the calibration's own
    size); ``fov_deg`` applies to the classical models (default 180) and clips
    Blender's polynomial; it is refused for calibration files, which fix their
    field of view themselves.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise JdrInputError(f"lens must be one of {LENS_GRAMMAR}, got {spec!r}")
    kind, sep, argument = spec.strip().partition(":")
    kind = kind.lower()
    if kind in CLASSICAL_MODELS and not sep:
        if size is None:
            raise JdrInputError(f"lens '{spec}' needs a frame size (--size WxH)")
        return CLASSICAL_MODELS[kind](size[0], size[1], 180.0 if fov_deg is None else fov_deg)
    if kind == "polynomial" and sep:
        if size is None:
            raise JdrInputError(f"lens '{spec}' needs a frame size (--size WxH)")
        try:
            coefficients = [float(v) for v in argument.split(",")]
        except ValueError:
            raise JdrInputError(f"lens '{spec}': the coefficients must be numbers, k0,k1,k2,k3,k4") from None
        if len(coefficients) != 5:
            raise JdrInputError(f"lens '{spec}': want 5 coefficients k0,k1,k2,k3,k4, got {len(coefficients)}")
        return BlenderPolynomial(coefficients, size[0], size[1], sensor_mm=sensor_mm,
                                 fov_deg=180.0 if fov_deg is None else fov_deg)
    if kind in ("kb", "ocam") and sep and argument:
        if fov_deg is not None:
            raise JdrInputError(f"lens '{spec}': --fov does not apply to a calibration file (it sets its own)")
        lens = read_calibration(argument, model=kind)
        if size is not None and tuple(size) != lens.size:
            try:
                lens = lens.scaled(*size)
            except JdrInputError as exc:
                raise JdrInputError(f"{argument}: {exc}") from None
        return lens
    raise JdrInputError(f"unknown lens '{spec}' (want {LENS_GRAMMAR})")


def read_calibration(path: str | os.PathLike, *, model: str | None = None) -> Lens:
    """Read a fisheye calibration file (module docstring) into a :class:`KannalaBrandt` or :class:`Scaramuzza`.

    Parameters
    ----------
    path : path-like
        The file.
    model : {"kb", "ocam"}, optional
        The model the caller expects; a file of the other model is refused.

    Raises
    ------
    JdrInputError
        Naming the file and the problem: missing, unreadable, unknown format,
        missing keys, or a calibration of another camera model.
    """
    path = Path(path)
    if not path.is_file():
        raise JdrInputError(f"{path}: {'is a folder' if path.is_dir() else 'no such calibration file'}")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise JdrInputError(f"{path}: not a readable text file ({type(exc).__name__})") from None
    stripped = text.lstrip()
    if stripped.startswith("%YAML") or stripped.startswith("<?xml") or stripped.startswith("<opencv_storage"):
        found, lens = "kb", _read_filestorage(path)
    elif _looks_like_ocam(text):
        found, lens = "ocam", _read_ocam(path, text)
    elif path.suffix.lower() in (".yaml", ".yml") or ":" in stripped.split("\n", 1)[0]:
        found, lens = "kb", _read_yaml(path, text)
    else:
        raise JdrInputError(f"{path}: unknown calibration format (want an OpenCV YAML/XML, a Kalibr camchain "
                            "YAML or an OCamCalib calib_results.txt)")
    if model is not None and model != found:
        names = {"kb": "a Kannala-Brandt (OpenCV/Kalibr)", "ocam": "an OCamCalib"}
        raise JdrInputError(f"{path}: holds {names[found]} calibration; use '{found}:{path}'")
    return lens


def _kb(path: Path, K, D, width, height) -> KannalaBrandt:
    try:
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    except (TypeError, ValueError):
        raise JdrInputError(f"{path}: camera_matrix is not a 3 x 3 matrix") from None
    D = np.asarray(D, dtype=np.float64).reshape(-1)
    if D.size != 4:
        kind = " (a pinhole radial-tangential calibration, not a fisheye one)" if D.size in (5, 8, 12, 14) else ""
        raise JdrInputError(f"{path}: distortion_coefficients has {D.size} values{kind}; the fisheye model "
                            "wants 4 (k1..k4)")
    try:
        width, height = int(width), int(height)
    except (TypeError, ValueError):
        raise JdrInputError(f"{path}: image width and height must be integers, got {width!r} x {height!r}") from None
    try:
        return KannalaBrandt(K, D, width, height)
    except JdrInputError as exc:
        raise JdrInputError(f"{path}: {exc}") from None


def _read_filestorage(path: Path) -> KannalaBrandt:
    import cv2

    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1].strip("> ")
        raise JdrInputError(f"{path}: not a readable OpenCV FileStorage file ({reason})") from None
    try:
        if not storage.isOpened():
            raise JdrInputError(f"{path}: not a readable OpenCV FileStorage file")
        values = {}
        for key in ("camera_matrix", "distortion_coefficients", "image_width", "image_height"):
            node = storage.getNode(key)
            if node.empty() or node.isNone():
                raise JdrInputError(f"{path}: no '{key}' (an OpenCV calibration file needs camera_matrix, "
                                    "distortion_coefficients, image_width, image_height)")
            values[key] = node.mat() if key in ("camera_matrix", "distortion_coefficients") else node.real()
        if values["camera_matrix"] is None or values["distortion_coefficients"] is None:
            raise JdrInputError(f"{path}: camera_matrix and distortion_coefficients must be matrices (!!opencv-matrix)")
    finally:
        storage.release()
    return _kb(path, values["camera_matrix"], values["distortion_coefficients"], values["image_width"],
               values["image_height"])


def _read_yaml(path: Path, text: str) -> KannalaBrandt:
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise JdrInputError(f"{path}: not valid YAML{line}") from None
    if not isinstance(data, dict):
        raise JdrInputError(f"{path}: unknown calibration format (a YAML file that is not a mapping)")
    if "camera_matrix" in data:  # ROS camera_info or an OpenCV file without its %YAML header
        def matrix(key):
            value = data.get(key)
            if isinstance(value, dict):
                value = value.get("data")
            if value is None:
                raise JdrInputError(f"{path}: no '{key}'")
            return value

        model = str(data.get("distortion_model", "equidistant")).lower()
        if model not in ("equidistant", "fisheye", "kannala_brandt"):
            raise JdrInputError(f"{path}: distortion_model '{model}' is not the fisheye (equidistant) model")
        for key in ("image_width", "image_height"):
            if key not in data:
                raise JdrInputError(f"{path}: no '{key}'")
        return _kb(path, matrix("camera_matrix"), matrix("distortion_coefficients"), data["image_width"],
                   data["image_height"])
    cameras = {k: v for k, v in data.items() if isinstance(v, dict) and "intrinsics" in v}
    if not cameras:
        raise JdrInputError(f"{path}: unknown calibration format (no camera_matrix, and no Kalibr camera with "
                            "'intrinsics')")
    name = "cam0" if "cam0" in cameras else sorted(cameras)[0]
    cam = cameras[name]
    for key in ("intrinsics", "distortion_coeffs", "resolution"):
        if key not in cam:
            raise JdrInputError(f"{path}: Kalibr camera '{name}' has no '{key}'")
    if str(cam.get("camera_model", "pinhole")).lower() != "pinhole" or \
            str(cam.get("distortion_model", "")).lower() != "equidistant":
        raise JdrInputError(f"{path}: Kalibr camera '{name}' is {cam.get('camera_model')}-"
                            f"{cam.get('distortion_model')}; jdr reads pinhole-equidistant (Kannala-Brandt)")
    try:
        fu, fv, pu, pv = (float(v) for v in cam["intrinsics"])
        width, height = cam["resolution"]
    except (TypeError, ValueError):
        raise JdrInputError(f"{path}: Kalibr camera '{name}': intrinsics must be [fu, fv, pu, pv] and resolution "
                            "[width, height]") from None
    return _kb(path, [[fu, 0, pu], [0, fv, pv], [0, 0, 1]], cam["distortion_coeffs"], width, height)


def _looks_like_ocam(text: str) -> bool:
    return "polynomial coefficients for the DIRECT mapping" in text or \
        ("#center" in text and "#affine parameters" in text)


def _read_ocam(path: Path, text: str) -> Scaramuzza:
    lines = [line.split() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    try:
        numbers = [[float(v) for v in line] for line in lines]
    except ValueError:
        raise JdrInputError(f"{path}: OCamCalib file holds a line that is not numbers") from None
    if len(numbers) < 5:
        raise JdrInputError(f"{path}: OCamCalib file needs 5 data lines (pol, invpol, centre, affine, size), "
                            f"got {len(numbers)}")
    pol_line, inv_line, centre, affine, size = numbers[:5]

    def polynomial(line, name):
        if not line or line[0] != int(line[0]) or int(line[0]) != len(line) - 1:
            raise JdrInputError(f"{path}: the {name} line must start with its length, then that many coefficients")
        return line[1:]

    pol = polynomial(pol_line, "direct polynomial")
    invpol = polynomial(inv_line, "inverse polynomial")
    if len(centre) != 2 or len(affine) != 3 or len(size) != 2:
        raise JdrInputError(f"{path}: want 2 centre values (row, column), 3 affine values (c, d, e) and the "
                            "image size (height, width)")
    height, width = size
    if height != int(height) or width != int(width):
        raise JdrInputError(f"{path}: the image size must be whole pixels, got {height} x {width}")
    try:
        return Scaramuzza(pol, invpol, centre[0], centre[1], *affine, width=int(width), height=int(height))
    except JdrInputError as exc:
        raise JdrInputError(f"{path}: {exc}") from None


def write_opencv_yaml(path: str | os.PathLike, lens: KannalaBrandt, *, rms: float | None = None,
                      comment: str | None = None, quality: str | None = None) -> Path:
    """Write ``lens`` as an OpenCV FileStorage YAML (atomically) that ``cv2.FileStorage`` and jdr read back.

    Keys as OpenCV's calibration sample writes them: ``image_width``,
    ``image_height``, ``camera_matrix``, ``distortion_coefficients`` (4 x 1),
    ``distortion_model: fisheye``, and ``avg_reprojection_error`` when given; ``quality``
    (jdr's calibration gate: ``ok``, or ``forced: <reasons>``) as ``jdr_quality``, so a
    forced calibration says so in every file it writes.
    """
    import cv2

    from ..files import atomic_path

    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml"):
        raise JdrInputError(f"{path}: an OpenCV calibration file must end in .yaml, .yml or .xml")
    with atomic_path(path) as tmp:
        storage = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        try:
            if comment:
                storage.writeComment(comment)
            storage.write("image_width", int(lens.width))
            storage.write("image_height", int(lens.height))
            storage.write("camera_matrix", np.asarray(lens.K, dtype=np.float64))
            storage.write("distortion_coefficients", np.asarray(lens.D, dtype=np.float64).reshape(4, 1))
            storage.write("distortion_model", "fisheye")
            if rms is not None:
                storage.write("avg_reprojection_error", float(rms))
            if quality is not None:
                storage.write("jdr_quality", str(quality))
        finally:
            storage.release()
    return path


def lens_from_dict(data: dict) -> Lens:
    """Rebuild a lens from its :meth:`Lens.to_dict` description (e.g. a map's ``lens`` attribute)."""
    if not isinstance(data, dict) or "model" not in data:
        raise JdrInputError(f"not a lens description: {data!r}")
    model = data["model"]
    try:
        if model in CLASSICAL_MODELS:
            return CLASSICAL_MODELS[model](data["width"], data["height"], data["fov_deg"],
                                           centre=tuple(data["centre"]) if data.get("centre") else None)
        if model == "kannala_brandt":
            return KannalaBrandt(data["K"], data["D"], data["width"], data["height"], fov_deg=data.get("fov_deg"))
        if model == "scaramuzza":
            return Scaramuzza(data["pol"], data.get("invpol"), data["xc"], data["yc"], data["c"], data["d"],
                              data["e"], data["width"], data["height"])
        if model == "blender_polynomial":
            return BlenderPolynomial(data["coefficients"], data["width"], data["height"],
                                     sensor_mm=data.get("sensor_mm", 36.0), fov_deg=data.get("fov_deg", 180.0))
    except KeyError as exc:
        raise JdrInputError(f"lens description of model '{model}' lacks {exc}") from None
    raise JdrInputError(f"unknown lens model '{model}'")

