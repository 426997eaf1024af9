"""The manifest of a rendered dataset (format ``jdr-dataset/1``): its views, identity and files.

Layout written (the York layout, so :class:`jdr.datasets.PairedDataset` reads it)::

    DIR/<scene>/fisheye/NNNN.png        DIR/<scene>/perspective/NNNN.png
    DIR/<scene>/fisheye/NNNN.exr        DIR/<scene>/perspective/NNNN.exr  (scene-linear, same render)
    DIR/chessboards/NNNN.png            DIR/calibration.h5  (jdr calibrate; with no boards, the exact map)
    DIR/<scene>/maps/NNNN.h5            (--lens-random: each pair's own exact map)
    DIR/manifest.json                   (or DIR/manifests/shard-K-of-N.json per shard)

``manifest.json`` holds the settings, the seed, bpy and jdr versions, the
environments that rendered it (:func:`jdr.environment.capture` with bpy, by id),
and one entry per file: sha256, render seconds, environment id, scene, frame,
camera and pose (for chessboards the true board pose, OpenCV frame), and for scene views
``linear``: the scene-linear OpenEXR's path and sha256. A view counts as done only when
its files exist and match their recorded sha256 (:func:`intact`). The manifest is
rewritten atomically after every view (:func:`write_manifest`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from jdr.errors import JdrInputError
from jdr.files import sha256_file

from .presets import frames_of
from .render import BOARD_SQUARES

__all__ = ["FORMAT", "View", "plan", "parse_shard", "load_manifest", "write_manifest", "identity", "intact",
           "linear_intact", "linear_files", "own_map_files"]

FORMAT = "jdr-dataset/1"


@dataclass(frozen=True)
class View:
    """One image to render: its place in the plan, its kind, scene and frame number."""

    index: int
    kind: str          # "fisheye", "perspective" or "chessboard"
    scene: str         # scene name, or "chessboards"
    frame: int

    @property
    def relpath(self) -> str:
        """The view's PNG, relative to the dataset folder."""
        folder = "chessboards" if self.kind == "chessboard" else f"{self.scene}/{self.kind}"
        return f"{folder}/{self.frame:04d}.png"


def plan(scenes, frames, boards: int) -> list[View]:
    """Every view of the dataset in a fixed order (the basis of sharding); ``frames`` per scene or for all."""
    views = []
    for scene in scenes:
        for frame in range(1, frames_of(frames, scene) + 1):
            for kind in ("fisheye", "perspective"):
                views.append(View(len(views), kind, scene, frame))
    for frame in range(1, boards + 1):
        views.append(View(len(views), "chessboard", "chessboards", frame))
    return views


def parse_shard(text: str | None) -> tuple[int, int]:
    """``"K/N"`` (1 <= K <= N) -> (K, N); None -> (1, 1)."""
    if text is None:
        return 1, 1
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise JdrInputError(f"--shard must look like K/N, got '{text}'") from None
    if not 1 <= k <= n:
        raise JdrInputError(f"--shard K/N needs 1 <= K <= N, got '{text}'")
    return k, n


def write_manifest(path: Path, data: dict) -> None:
    """Write a manifest (or any JSON record) to a temporary name and rename it into place."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _manifest_paths(root: Path) -> list[Path]:
    paths = [root / "manifest.json"] if (root / "manifest.json").is_file() else []
    if (root / "manifests").is_dir():
        paths += sorted((root / "manifests").glob("shard-*.json"))
    return paths


def _read_one(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: unreadable manifest ({exc.__class__.__name__})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise JdrInputError(f"{path}: not a jdr dataset manifest (no \"format\": \"{FORMAT}\" object)")
    for name in ("identity", "settings", "files"):
        if not isinstance(data.get(name), dict):
            raise JdrInputError(f"{path}: damaged jdr dataset manifest ('{name}' is missing or not an object)")
    return data


def load_manifest(root: str | os.PathLike) -> dict | None:
    """The dataset's manifest, merged over ``manifest.json`` and every shard manifest; None if none."""
    merged = None
    for path in _manifest_paths(Path(root)):
        data = _read_one(path)
        if merged is None:
            merged = dict(data, files=dict(data.get("files", {})))
            continue
        if data.get("identity") != merged.get("identity"):
            raise JdrInputError(f"{path}: shard manifest of a different dataset")
        merged["files"].update(data.get("files", {}))
        merged.setdefault("environments", {}).update(data.get("environments", {}))
    return merged


def identity(settings: dict) -> dict:
    """The settings that define the dataset: what must match for a re-run to continue it.

    The frame height and the lens join only when they differ from the square
    equidistant default, so datasets rendered before lenses had names keep their identity.
    """
    keys = ("scenes", "frames", "boards", "size", "fov_deg", "focal_mm", "sensor_mm", "samples", "board_samples",
            "denoise", "seed", "square_m")
    found = {k: settings[k] for k in keys}
    for key in ("height", "lens", "master"):
        if settings.get(key) is not None:
            found[key] = settings[key]
    # OIDN on the boards joins only when it differs from the scenes' (None meant "as the scenes")
    if settings.get("board_denoise") is not None and bool(settings["board_denoise"]) != bool(settings["denoise"]):
        found["board_denoise"] = bool(settings["board_denoise"])
    if settings.get("fast"):
        found["fast"] = True
    if settings.get("lens_random"):
        found["lens_random"] = True
    if settings.get("texture_sha256"):
        found["texture_sha256"] = list(settings["texture_sha256"])
    if list(settings.get("board_squares") or BOARD_SQUARES) != list(BOARD_SQUARES):
        found["board_squares"] = list(settings["board_squares"])
    return found


def intact(root: Path, relpath: str, entry: dict | None) -> bool:
    """Whether a file the manifest lists exists with its recorded sha256 (and so does its own map, if it has one)."""
    path = root / relpath
    if entry is None or not path.is_file() or sha256_file(path) != entry.get("sha256"):
        return False
    own_map = entry.get("map")
    return not isinstance(own_map, dict) or intact(root, own_map.get("path", ""), own_map)


def linear_intact(root: Path, entry: dict | None) -> bool:
    """Whether a scene view's scene-linear OpenEXR exists with its recorded sha256."""
    linear = (entry or {}).get("linear")
    return isinstance(linear, dict) and intact(root, linear.get("path", ""), linear)


def own_map_files(manifest: dict) -> dict[str, dict]:
    """The maps of their own that views have (``--lens-random``): ``{relative path: its entry}``."""
    return {e["map"]["path"]: e["map"] for e in manifest["files"].values() if isinstance(e.get("map"), dict)}


def linear_files(manifest: dict) -> dict[str, dict]:
    """The linear (OpenEXR) files a manifest lists: ``{relative path: its entry}``."""
    return {e["linear"]["path"]: e["linear"] for e in manifest["files"].values() if isinstance(e.get("linear"), dict)}
