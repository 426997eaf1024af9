"""``jdr warp``: the fisheye view of photographs, written in the dataset layout.

Each photo is taken as the pinhole image of the rectified target (:class:`jdr.cameras.Pinhole`,
``focal_mm`` on a ``sensor_mm`` sensor: the thesis's 16 mm on 36 mm unless told): it is
centre-cropped to the target's aspect and resized to its frame (``cv2.INTER_AREA``), and
that image is the pair's ``perspective`` view. The ``fisheye`` view is the same scene
through ``lens``: each fisheye pixel is the mean, in linear light, of ``supersample`` x
``supersample`` rays through it, each ray projected into the pinhole image and sampled
bilinearly; rays the photo does not cover (outside its field of view, or behind the
camera) are left out, and a pixel none of whose rays lands in the photo is black. The
exact reverse map (:func:`jdr.maps.lens_map`) goes to ``calibration.h5`` (as ``analytic``,
and as ``calibrated``: nothing was calibrated), so ``jdr bench`` and :mod:`jdr.learn.data`
read the folder unchanged. ``warp.json`` records the settings and every file's source and
sha256; a re-run with the same settings keeps the frames already written.

This brings real image statistics to training and benchmarking (the protocol of learned
fisheye-rectification work, which warps Places2 photos).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from jdr.errors import JdrInputError
from jdr.files import atomic_path, check_output_dir, read_image, sha256_file, write_image

__all__ = ["WarpSettings", "warp_photos", "PHOTO_SUFFIXES", "WARP_FORMAT"]

WARP_FORMAT = "jdr-warp/1"
PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class WarpSettings:
    """How photos become pairs (the module docstring); what must match for a re-run to continue."""

    lens: str = "equidistant"
    fov_deg: float | None = None
    size: tuple[int, int] = (512, 512)
    target_size: tuple[int, int] | None = None
    focal_mm: float = 16.0
    sensor_mm: float = 36.0
    supersample: int = 4
    scene: str = "photos"

    @property
    def target(self) -> tuple[int, int]:
        """The pinhole frame ``(W, H)``: ``target_size``, else the fisheye's."""
        return tuple(self.target_size or self.size)


def warp_photos(photos: str | os.PathLike, out: str | os.PathLike, settings: WarpSettings = WarpSettings(), *,
                progress: bool = True) -> dict:
    """Write the fisheye and pinhole views of every photo in ``photos`` to ``out``; returns the record.

    Raises
    ------
    JdrInputError
        No such folder or no photo in it, an unreadable photo, bad settings, or an ``out`` that holds
        another warp (other settings) or is not a folder.
    """
    folder = Path(photos)
    if not folder.is_dir():
        raise JdrInputError(f"{folder}: {'is not a folder' if folder.exists() else 'no such folder of photos'}")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise JdrInputError(f"{folder}: no photos ({', '.join(PHOTO_SUFFIXES)})")
    lens, sampler = _check(settings)
    root = check_output_dir(out)
    record = _open_record(root, settings)
    from tqdm import tqdm

    root.mkdir(parents=True, exist_ok=True)
    for index, path in enumerate(tqdm(files, desc=f"warp {folder.name}", unit="photo", disable=not progress), 1):
        _warp_one(root, record, settings, sampler, path, index)
    _write_map(root, lens, settings)
    return record


def _check(settings: WarpSettings):
    """The lens and the fisheye's ray sampler of ``settings``, refused in one line where they are bad."""
    from jdr.cameras import parse_lens

    for name, value in (("size", settings.size), ("target size", settings.target)):
        w, h = value
        if min(w, h) < 16 or w % 2 or h % 2:
            raise JdrInputError(f"--{name.replace(' ', '-')} must be even and >= 16 each way, got {w} x {h}")
    if not (isinstance(settings.supersample, int) and 1 <= settings.supersample <= 8):
        raise JdrInputError(f"--supersample must be an integer in 1..8, got {settings.supersample!r}")
    if not (settings.focal_mm > 0 and settings.sensor_mm > 0):
        raise JdrInputError("--focal-mm and --sensor-mm must be > 0")
    if not settings.scene or any(c in settings.scene for c in "/\\") or settings.scene.startswith("."):
        raise JdrInputError(f"--scene must be a folder name, got {settings.scene!r}")
    lens = parse_lens(settings.lens, tuple(settings.size), fov_deg=settings.fov_deg)
    return lens, _sampler(lens, settings)


def _sampler(lens, settings: WarpSettings) -> tuple[np.ndarray, np.ndarray]:
    """Where each fisheye sub-pixel ray lands in the pinhole image: ``(s^2, H, W)`` x and y.

    NaN where it lands nowhere: behind the camera, beyond the lens's field, outside the frame.
    """
    from jdr.cameras import Pinhole

    width, height = settings.size
    tw, th = settings.target
    pinhole = Pinhole(tw, settings.focal_mm, settings.sensor_mm, height=th)
    s = settings.supersample
    offsets = (np.arange(s) + 0.5) / s - 0.5
    xs, ys = [], []
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    for dy in offsets:
        for dx in offsets:
            rays = lens.unproject(u + dx, v + dy)
            with np.errstate(divide="ignore", invalid="ignore"):
                front = np.isfinite(rays).all(axis=-1) & (rays[..., 2] > 1e-9)
                safe = np.where(front[..., None], rays, np.array([0.0, 0.0, 1.0]))
                x, y = pinhole.project(safe)
            inside = front & (x >= -0.5) & (x <= tw - 0.5) & (y >= -0.5) & (y <= th - 0.5)
            xs.append(np.where(inside, x, np.nan).astype(np.float32))
            ys.append(np.where(inside, y, np.nan).astype(np.float32))
    return np.stack(xs), np.stack(ys)


def _target_of(photo: np.ndarray, target: tuple[int, int]) -> np.ndarray:
    """The photo centre-cropped to the target's aspect and resized (area filter) to its frame."""
    tw, th = target
    h, w = photo.shape[:2]
    if w * th > h * tw:  # wider than the target: crop the sides
        crop = int(round(h * tw / th))
        photo = photo[:, (w - crop) // 2:(w - crop) // 2 + crop]
    else:
        crop = int(round(w * th / tw))
        photo = photo[(h - crop) // 2:(h - crop) // 2 + crop]
    interpolation = cv2.INTER_AREA if photo.shape[1] >= tw else cv2.INTER_CUBIC
    return np.clip(cv2.resize(photo.astype(np.float32), (tw, th), interpolation=interpolation), 0.0, 1.0)


def _fisheye_of(target: np.ndarray, sampler) -> np.ndarray:
    """The fisheye view of the pinhole image ``target``: each pixel the linear-light mean of its rays."""
    from jdr.isp import srgb_decode, srgb_encode

    linear = srgb_decode(target).astype(np.float32)
    xs, ys = sampler
    total = np.zeros(xs.shape[1:] + (3,), np.float32)
    count = np.zeros(xs.shape[1:], np.float32)
    for x, y in zip(xs, ys, strict=True):
        hit = np.isfinite(x)
        sample = cv2.remap(linear, np.nan_to_num(x, nan=-10.0), np.nan_to_num(y, nan=-10.0), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
        total += np.where(hit[..., None], sample, 0.0)
        count += hit
    mean = np.divide(total, count[..., None], out=np.zeros_like(total), where=count[..., None] > 0)
    return np.clip(srgb_encode(mean), 0.0, 1.0)


def _open_record(root: Path, settings: WarpSettings) -> dict:
    path = root / "warp.json"
    described = json.loads(json.dumps(asdict(settings)))
    if root.exists() and any(root.iterdir()) and not path.is_file():
        raise JdrInputError(f"{root}: is not empty and holds no warp.json; choose another --out")
    if not path.is_file():
        return {"format": WARP_FORMAT, "settings": described, "files": {}}
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: unreadable ({type(exc).__name__})") from None
    if not isinstance(record, dict) or record.get("format") != WARP_FORMAT or not isinstance(record.get("files"), dict):
        raise JdrInputError(f"{path}: not a jdr warp record")
    if record.get("settings") != described:
        raise JdrInputError(f"{root}: holds a warp with other settings; choose another --out")
    return record


def _warp_one(root: Path, record: dict, settings: WarpSettings, sampler, path: Path, index: int) -> None:
    rel_fish, rel_pin = (f"{settings.scene}/{kind}/{index:04d}.png" for kind in ("fisheye", "perspective"))
    done = record["files"].get(rel_fish)
    if (done and done.get("source") == path.name and (root / rel_fish).is_file() and (root / rel_pin).is_file()
            and sha256_file(root / rel_fish) == done.get("sha256")):
        return
    photo = read_image(path)  # a damaged or unreadable file is one JdrInputError line naming it
    if photo.ndim == 2:
        photo = np.repeat(photo[..., None], 3, axis=-1)
    target = _target_of(photo[..., :3], settings.target)
    write_image(root / rel_pin, target)
    write_image(root / rel_fish, _fisheye_of(target, sampler))
    record["files"][rel_fish] = {"source": path.name, "sha256": sha256_file(root / rel_fish),
                                 "perspective_sha256": sha256_file(root / rel_pin)}
    with atomic_path(root / "warp.json") as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))


def _write_map(root: Path, lens, settings: WarpSettings) -> None:
    from jdr.maps import lens_map, write_known_lens_map

    exact = lens_map(lens, settings.target, focal_mm=settings.focal_mm, sensor_mm=settings.sensor_mm)
    write_known_lens_map(root / "calibration.h5", exact)
