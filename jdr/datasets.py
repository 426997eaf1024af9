"""Readers for paired fisheye/pinhole datasets in the York layout.

The layout of the thesis's public dataset (Lan et al. 2020), also written by
``jdr render``::

    ROOT/<scene>/fisheye/NNNN.(bmp|png)
    ROOT/<scene>/perspective/NNNN.(bmp|png)
    ROOT/<map>.(mat|h5)            one reverse map (or calibration.h5 with several)
    ROOT/<scene>/maps/NNNN.h5      optional: a pair's own map (each view its own lens,
                                   jdr render --lens-random); then the root map may be absent
    ROOT/<scene>/*/NNNN.exr        optional: scene-linear RGB of the same views (jdr render),
                                   for the raw protocol

Any folder in this layout works, so users can drop their own pairs in.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import JdrInputError
from .files import LINEAR_SUFFIX, read_image, read_linear
from .maps import RectificationMap, read_map

__all__ = ["Pair", "PairedDataset", "IMAGE_SUFFIXES", "dataset_fingerprint", "parse_frames"]

IMAGE_SUFFIXES = (".png", ".bmp")


@dataclass
class Pair:
    """One fisheye/pinhole pair: float RGB images in [0, 1] and the shared map.

    With ``linear=True`` also their scene-linear RGB (float32, not clipped).
    """

    scene: str
    frame: str
    fisheye: np.ndarray
    pinhole: np.ndarray
    map: RectificationMap
    fisheye_linear: np.ndarray | None = None
    pinhole_linear: np.ndarray | None = None


class PairedDataset:
    """A dataset in the York layout.

    Parameters
    ----------
    root : path-like
        The dataset folder.
    map_kind : {"calibrated", "analytic"}, optional
        Which map to use from a multi-map HDF5 file (``calibration.h5``).
    map_path : path-like, optional
        Use this map file instead of the one at the root.

    Examples
    --------
    >>> data = PairedDataset("../shared/york")          # doctest: +SKIP
    >>> for pair in data:                               # doctest: +SKIP
    ...     print(pair.scene, pair.frame, pair.fisheye.shape)
    """

    def __init__(self, root: str | os.PathLike, *, map_kind: str | None = None,
                 map_path: str | os.PathLike | None = None):
        self.root = Path(root)
        if not self.root.is_dir():
            raise JdrInputError(f"{self.root}: no such dataset folder")
        self._frames, self._unpaired = {}, {}
        for scene_dir in sorted(p for p in self.root.iterdir() if p.is_dir()):
            fish, persp = scene_dir / "fisheye", scene_dir / "perspective"
            if not (fish.is_dir() and persp.is_dir()):
                continue
            stems = {p.stem: p for p in fish.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
            pinholes = {p.stem: p for p in persp.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
            frames = sorted(set(stems) & set(pinholes))
            if frames:
                self._frames[scene_dir.name] = {f: (stems[f], pinholes[f]) for f in frames}
                self._unpaired[scene_dir.name] = sorted(
                    [("fisheye", stems[f]) for f in set(stems) - set(pinholes)]
                    + [("perspective", pinholes[f]) for f in set(pinholes) - set(stems)], key=lambda k: k[1].name)
        if not self._frames:
            raise JdrInputError(f"{self.root}: no <scene>/fisheye and <scene>/perspective image pairs")
        self._own_maps = {} if map_path is not None else self._find_own_maps()
        self.map_path = Path(map_path) if map_path is not None else self._find_map()
        if self.map_path is None:  # every pair has its own map: the first stands for the frame's shape
            scene = self.scenes[0]
            self.map = read_map(self._own_maps[scene][self.frames(scene)[0]])
        else:
            self.map = read_map(self.map_path, kind=map_kind)

    def _find_own_maps(self) -> dict[str, dict[str, Path]]:
        """``<scene>/maps/<frame>.h5`` of the pairs that have their own map."""
        found = {}
        for scene, frames in self._frames.items():
            own = {f: self.root / scene / "maps" / f"{f}.h5" for f in frames}
            own = {f: path for f, path in own.items() if path.is_file()}
            if own:
                found[scene] = own
        return found

    def _find_map(self) -> Path | None:
        preferred = self.root / "calibration.h5"
        if preferred.is_file():
            return preferred
        candidates = sorted(p for p in self.root.iterdir()
                            if p.is_file() and p.suffix.lower() in (".mat", ".h5", ".hdf5"))
        if not candidates and self._own_maps:
            missing = [f"{s}/{f}" for s in self.scenes for f in self.frames(s) if f not in self._own_maps.get(s, {})]
            if missing:
                raise JdrInputError(f"{self.root}: no map at the root, and {len(missing)} pairs have none of their "
                                    f"own (first: {missing[0]}; expected {missing[0].split('/')[0]}/maps/"
                                    f"{missing[0].split('/')[1]}.h5)")
            return None
        if len(candidates) != 1:
            found = ", ".join(p.name for p in candidates) or "none"
            raise JdrInputError(f"{self.root}: expected one .mat or .h5 map at the root, found {found}")
        return candidates[0]

    def map_path_of(self, scene: str, frame: str) -> Path:
        """The map file of one pair: its own (``<scene>/maps/<frame>.h5``) if it has one, else the root's."""
        own = self._own_maps.get(scene, {}).get(frame)
        return own if own is not None else self.map_path

    def map_of(self, scene: str, frame: str) -> RectificationMap:
        """The reverse map of one pair (its own, or the dataset's shared map)."""
        own = self._own_maps.get(scene, {}).get(frame)
        return self.map if own is None else read_map(own)

    @property
    def per_pair_maps(self) -> bool:
        """Whether some pairs have maps of their own."""
        return bool(self._own_maps)

    @property
    def scenes(self) -> list[str]:
        """The scene folders, in order."""
        return list(self._frames)

    def frames(self, scene: str) -> list[str]:
        """The frame stems of ``scene`` that have both a fisheye and a perspective image."""
        if scene not in self._frames:
            raise JdrInputError(f"{self.root}: no scene '{scene}' (scenes: {', '.join(self.scenes)})")
        return list(self._frames[scene])

    def unpaired(self, scene: str) -> list[tuple[str, Path]]:
        """Images of ``scene`` without a partner.

        ``(folder, path)`` for a fisheye image with no perspective image of the same stem, or the other way
        round. They are not pairs.
        """
        self.frames(scene)
        return list(self._unpaired.get(scene, []))

    def __len__(self) -> int:
        return sum(len(f) for f in self._frames.values())

    def paths(self, scene: str, frame: str) -> tuple[Path, Path]:
        """The fisheye and pinhole image files of one pair."""
        if frame not in self.frames(scene):
            raise JdrInputError(f"{self.root}: scene '{scene}' has no frame '{frame}'")
        return self._frames[scene][frame]

    def linear_paths(self, scene: str, frame: str) -> tuple[Path, Path]:
        """The scene-linear OpenEXR files of one pair (``NNNN.exr`` beside the images).

        Raises
        ------
        JdrInputError
            When either is missing, naming the command that adds them.
        """
        paths = tuple(p.with_suffix(LINEAR_SUFFIX) for p in self.paths(scene, frame))
        for path in paths:
            if not path.is_file():
                raise JdrInputError(f"{path}: no linear render (the raw protocol needs them; 'jdr render --out "
                                    f"{self.root} ...' with the dataset's own settings adds them)")
        return paths

    def load(self, scene: str, frame: str, *, linear: bool = False) -> Pair:
        """Read one pair; the images must have the map's shape (pinhole) and even size (fisheye).

        With ``linear``, also the pair's linear renders, which must match the images' shapes.
        """
        fish_path, pin_path = self.paths(scene, frame)
        fisheye, pinhole = read_image(fish_path), read_image(pin_path)
        for path, image in ((fish_path, fisheye), (pin_path, pinhole)):
            if image.ndim != 3:
                raise JdrInputError(f"{path}: expected an RGB image, got shape {image.shape}")
        rmap = self.map_of(scene, frame)
        if pinhole.shape[:2] != rmap.shape:
            raise JdrInputError(f"{pin_path}: image {pinhole.shape[:2]} does not match the map {rmap.shape}")
        pair = Pair(scene, frame, fisheye, pinhole, rmap)
        if linear:
            lin_paths = self.linear_paths(scene, frame)
            pair.fisheye_linear, pair.pinhole_linear = (read_linear(p) for p in lin_paths)
            for path, image, like in zip(lin_paths, (pair.fisheye_linear, pair.pinhole_linear), (fisheye, pinhole)):
                if image.shape != like.shape:
                    raise JdrInputError(f"{path}: linear render {image.shape[1]} x {image.shape[0]} does not match "
                                        f"its image {like.shape[1]} x {like.shape[0]}")
        return pair

    def __iter__(self) -> Iterator[Pair]:
        for scene, frames in self._frames.items():
            for frame in frames:
                yield self.load(scene, frame)


def parse_frames(text: str | None, *, option: str = "--frames") -> set[int] | None:
    """``"1,2,5-8"`` -> the frame numbers (matched against the numeric file stems); None or ``""`` -> None.

    ``option`` names the command-line option in the one-line error.

    >>> sorted(parse_frames("1,3,5-7"))
    [1, 3, 5, 6, 7]
    """
    if not text:
        return None
    frames = set()
    for part in text.split(","):
        if part.strip().startswith("-"):
            raise JdrInputError(f"{option} wants numbers >= 0 and ranges like 1,3,5-8, got '{text}'")
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                frames.update(range(lo, hi + 1))
            else:
                frames.add(int(part))
        except ValueError:
            raise JdrInputError(f"{option} wants numbers and ranges like 1,3,5-8, got '{text}'") from None
        if "-" in part and lo > hi:
            raise JdrInputError(f"{option} range '{part}' is empty (start > end)")
    return frames


def dataset_fingerprint(data: PairedDataset) -> str:
    """16 hex digits identifying a dataset.

    Its pair files (names and sizes) and the values of every reverse map in its map file.

    ``jdr bench`` records it as ``dataset_id`` in every row; ``jdr verify --csv``
    recomputes it to show that a result file's numbers are about these files. Since jdr 0.2 the
    maps' values count, not the map file's bytes: a calibration file that gains an attribute or a
    group (its predicted uncertainty, the corner rule) keeps its dataset's id while its maps stay.
    """
    digest = hashlib.sha256()
    for scene in data.scenes:
        for frame in data.frames(scene):
            for path in data.paths(scene, frame):
                digest.update(f"{path.relative_to(data.root)}|{path.stat().st_size}\n".encode())
    if data.map_path is not None:
        digest.update(map_values_digest(data.map_path))
    for scene in data.scenes:  # maps of their own (jdr render --lens-random): each one's values
        for frame in data.frames(scene):
            own = data.map_path_of(scene, frame)
            if own != data.map_path:
                digest.update(f"{own.relative_to(data.root)}\n".encode() + map_values_digest(own))
    return digest.hexdigest()[:16]


def map_values_digest(path: str | os.PathLike) -> bytes:
    """SHA-256 over every reverse map a map file holds (``calibrated`` and ``analytic`` groups, or its one map).

    Each map's kind, shape and float32 little-endian values.
    """
    path = Path(path)
    kinds = [None] if path.suffix.lower() == ".mat" else []
    if not kinds:
        import h5py

        with h5py.File(path, "r") as handle:
            kinds = [k for k in ("calibrated", "analytic") if k in handle] or [None]
    digest = hashlib.sha256()
    for kind in kinds:
        rmap = read_map(path, kind=kind)
        digest.update(f"{kind}|{rmap.map_x.shape}\n".encode())
        for values in (rmap.map_x, rmap.map_y):
            digest.update(np.ascontiguousarray(values, dtype="<f4").tobytes())
    return digest.digest()
