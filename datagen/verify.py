"""``jdr verify DIR``: whether a folder is exactly the dataset its manifest describes.

Checks, and reports one line per problem:

- every file of the manifest is there and has its recorded sha256 (missing,
  altered), and no other file lies among the images (extra; leftovers of an
  interrupted run included);
- ``calibration.h5``, when present, was made from this dataset (its recorded
  identity equals the manifest's);
- with ``--csv RESULTS.csv``: the dataset's fingerprint (pair files and map,
  :func:`jdr.datasets.dataset_fingerprint`) equals the ``dataset_id`` the
  benchmark recorded, so the CSV's numbers are about these very files;
- with ``--reference OTHER``: a regeneration of the same dataset (same identity)
  elsewhere, image by image: PSNR of each image against the other folder's,
  which must reach ``--tolerance`` dB (renders on other hardware differ in
  noise, not in content).

Exit status 0 only when nothing is wrong, 1 when something is, 2 for bad input.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jdr.errors import JdrInputError

from .manifest import linear_files, load_manifest, own_map_files

__all__ = ["Verification", "verify_dataset", "METADATA_FILES"]

#: Files of a dataset folder that the manifest does not list (it cannot list itself).
METADATA_FILES = ("manifest.json", "calibration.h5", "README.md", "croissant.json")


@dataclass
class Verification:
    """What ``jdr verify`` found: files checked, problems (each one line), notes and PSNRs."""

    root: Path
    checked: int = 0
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    psnr: list[float] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether no problem was found."""
        return not self.problems


def _image_files(root: Path) -> set[str]:
    found = set()
    for path in root.rglob("*"):
        relative = path.relative_to(root).as_posix()
        if path.is_file() and relative not in METADATA_FILES and not relative.startswith("manifests/"):
            found.add(relative)
    return found


def _dataset_columns(path: Path) -> list[dict]:
    """The ``dataset_id`` and ``map_kind`` of every row of a bench CSV."""
    import csv as csv_module

    if not path.is_file():
        raise JdrInputError(f"{path}: {'is a folder, not a CSV file' if path.is_dir() else 'no such file'}")
    try:
        with path.open(newline="") as handle:
            reader = csv_module.DictReader(handle)
            if not {"dataset_id", "map_kind"} <= set(reader.fieldnames or ()):
                raise JdrInputError(f"{path}: not a jdr bench CSV (no dataset_id and map_kind columns)")
            rows = [{"dataset_id": r["dataset_id"], "map_kind": r["map_kind"]} for r in reader
                    if r.get("dataset_id") and r.get("map_kind")]
    except (UnicodeDecodeError, csv_module.Error):
        raise JdrInputError(f"{path}: not a jdr bench CSV (unreadable text)") from None
    if not rows:
        raise JdrInputError(f"{path}: no rows, so no dataset_id to check")
    return rows


def verify_dataset(root: str | os.PathLike, *, reference: str | os.PathLike | None = None,
                   tolerance: float | None = None, csv: str | os.PathLike | None = None) -> Verification:
    """Check ``root`` against its manifest (and a reference folder, and a results CSV).

    Every file the manifest lists must be there with its sha256, and nothing else;
    ``calibration.h5`` must have been made from this dataset; a results ``csv``'s
    ``dataset_id`` must be these files'; with ``reference`` (another render of the
    same dataset) every image must reach ``tolerance`` dB PSNR against its twin.
    """
    root = Path(root)
    if not root.is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if root.exists() else 'no such dataset folder'}")
    manifest = load_manifest(root)
    if manifest is None:
        raise JdrInputError(f"{root}: no manifest.json: not a folder written by 'jdr render'")
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise JdrInputError(f"--tolerance must be a PSNR in dB > 0, got {tolerance:g}")
    if (tolerance is None) != (reference is None):
        raise JdrInputError("--reference and --tolerance go together: the PSNR each image must reach against the "
                            "reference folder's")
    reference = None if reference is None else Path(reference)
    if reference is not None:
        _check_reference(reference, root, manifest)
    rows = None if csv is None else _dataset_columns(Path(csv))
    result = Verification(root)
    _check_files(result, root, manifest)
    _check_calibration(result, root, manifest)
    if rows is not None:
        _check_results(result, root, csv, rows)
    if reference is not None:
        _compare_reference(result, root, reference, manifest, tolerance)
    return result


def _check_reference(reference: Path, root: Path, manifest: dict) -> None:
    other = load_manifest(reference) if reference.is_dir() else None
    if other is None:
        raise JdrInputError(f"{reference}: no jdr dataset (no manifest.json) to compare with")
    if other.get("identity") != manifest.get("identity"):
        raise JdrInputError(f"{reference}: holds another dataset (its manifest's settings differ from "
                            f"{root}'s): nothing to compare")


def _check_files(result: Verification, root: Path, manifest: dict) -> None:
    """Every listed file present with its sha256; no file the manifest does not list."""
    from jdr.files import sha256_file

    files = dict(manifest["files"], **linear_files(manifest), **own_map_files(manifest))
    for relative in sorted(files):
        path = root / relative
        result.checked += 1
        if not path.is_file():
            result.problems.append(f"missing: {relative}")
        elif sha256_file(path) != files[relative].get("sha256"):
            result.problems.append(f"altered: {relative} (sha256 differs from the manifest)")
    for relative in sorted(_image_files(root) - set(files)):
        hint = " (a temporary file of an interrupted run)" if Path(relative).name.startswith(".") else ""
        result.problems.append(f"extra: {relative}{hint}")


def _check_calibration(result: Verification, root: Path, manifest: dict) -> None:
    """``calibration.h5`` made from this dataset (the manifest identity it records)."""
    calibration = root / "calibration.h5"
    settings = manifest["settings"]
    if settings.get("lens_random"):
        result.notes.append("each pair has its own exact map (SCENE/maps/NNNN.h5, checked above)")
        return
    if not settings.get("boards"):
        _check_exact_map(result, calibration, settings)
        return
    if not calibration.is_file():
        result.notes.append("no calibration.h5 (run 'jdr calibrate DIR' before benchmarking)")
        return
    import h5py

    try:
        with h5py.File(calibration, "r") as handle:
            recorded = handle["calibration"].attrs.get("manifest") if "calibration" in handle else None
    except OSError:
        recorded = None
        result.problems.append("altered: calibration.h5 (not a readable HDF5 file)")
    if recorded is not None:
        recorded = recorded.decode() if isinstance(recorded, bytes) else str(recorded)
        if json.loads(recorded) != manifest.get("identity"):
            result.problems.append("calibration.h5: made from another dataset (its recorded settings differ)")


def _check_exact_map(result: Verification, calibration: Path, settings: dict) -> None:
    """A dataset without chessboards: ``calibration.h5`` holds the exact map of its lens, both groups."""
    from jdr.maps import read_map

    from .dataset import exact_map

    if not calibration.is_file():
        result.problems.append("missing: calibration.h5 (the exact map of the lens; a re-run of jdr render writes it)")
        return
    want = exact_map(settings)
    for kind in ("analytic", "calibrated"):
        try:
            got = read_map(calibration, kind=kind)
        except JdrInputError:
            result.problems.append(f"altered: calibration.h5 (no readable '{kind}' map)")
            continue
        if got.shape != want.shape or not (np.array_equal(got.map_x, want.map_x)
                                           and np.array_equal(got.map_y, want.map_y)):
            result.problems.append(f"altered: calibration.h5 (its '{kind}' map is not the exact map of the lens)")
    result.checked += 1


def _check_results(result: Verification, root: Path, csv, rows: list[dict]) -> None:
    """A results CSV's ``dataset_id`` against these pair files and map."""
    from jdr.datasets import PairedDataset, dataset_fingerprint

    ids = sorted({r["dataset_id"] for r in rows})
    fingerprints = {}
    for kind in sorted({r["map_kind"] for r in rows}):
        try:
            data = PairedDataset(root, map_kind=kind if kind in ("analytic", "calibrated") else None)
            fingerprints[kind] = dataset_fingerprint(data)
        except JdrInputError as exc:
            result.problems.append(f"{csv}: its map '{kind}' cannot be read here ({exc})")
    matching = [k for k, f in fingerprints.items() if f in ids]
    if fingerprints and not matching:
        result.problems.append(f"{csv}: its rows are of dataset {', '.join(ids)}, this folder is "
                               f"{', '.join(sorted(set(fingerprints.values())))}: the numbers are not about "
                               "these files")
    elif matching:
        result.notes.append(f"{csv}: dataset_id {fingerprints[matching[0]]} matches these pair files and map")


def _compare_reference(result: Verification, root: Path, reference: Path, manifest: dict, tolerance: float) -> None:
    """Each PNG's PSNR against the reference render's; the linear files are checked by sha256."""
    from jdr.files import decode_image
    from jdr.metrics import psnr

    for relative in sorted(manifest["files"]):
        mine, theirs = root / relative, reference / relative
        if not (mine.is_file() and theirs.is_file()):
            if not theirs.is_file():
                result.problems.append(f"reference lacks {relative}")
            continue
        try:
            a, b = decode_image(mine), decode_image(theirs)
        except JdrInputError:
            a = b = None
        if a is None or b is None or a.shape != b.shape:
            result.problems.append(f"{relative}: cannot be compared with the reference (unreadable or "
                                   "another size)")
            continue
        value = psnr(a / 255.0, b / 255.0)
        result.psnr.append(value)
        if value < tolerance:
            result.problems.append(f"{relative}: {value:.1f} dB against the reference, below {tolerance:g} dB")
