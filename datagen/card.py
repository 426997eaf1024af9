"""Dataset cards: ``DIR/README.md`` (a datasheet) and ``DIR/croissant.json`` for a rendered dataset.

The datasheet follows Gebru et al., "Datasheets for Datasets" (Communications of
the ACM 64(12), 2021): what the dataset contains, how it was made (every
setting), the scenes and the licences of the photographs used as textures,
intended use and limits, how to cite, and the manifest's sha256. The
machine-readable twin is MLCommons Croissant 1.0 JSON-LD (Akhtar et al.,
"Croissant: A Metadata Format for ML-Ready Datasets", 2024), validated in the
test suite with ``mlcroissant``: one ``FileObject`` per metadata file, one
``FileSet`` per image kind, and a ``RecordSet`` of fisheye / pinhole pairs.

Both are rewritten (temporary name + rename) at the end of every ``jdr render``
run and by ``jdr render --merge``, so they describe the files that are there.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from jdr.citations import YORK_URL
from jdr.files import atomic_path, sha256_file

from .presets import PRESETS

__all__ = ["write_card", "TEXTURE_LICENCES", "SCENE_TEXTURES", "DATASET_LICENCE", "croissant"]

#: The photographs (shipped with scikit-image) that scenes use as textures, with their terms
#: as scikit-image's ``skimage.data`` documents them.
TEXTURE_LICENCES = {
    "astronaut": "public domain (NASA; 'no known copyright restrictions')",
    "coffee": "CC0 (photographer Rachel Michetti)",
    "chelsea": "CC0 (photographer Stefan van der Walt)",
    "cat": "CC0 (photographer Stefan van der Walt)",
    "rocket": "public domain (SpaceX, launch of DSCOVR on Falcon 9)",
    "immunohistochemistry": "no known copyright restrictions",
    "hubble_deep_field": "public domain (NASA)",
}
#: Which photographs each scene shows (the others are procedural: no licence beyond jdr's).
SCENE_TEXTURES = {
    "box": ("coffee", "chelsea", "rocket", "astronaut"),
    "gallery": ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "cat", "hubble_deep_field"),
    "room": ("astronaut", "coffee", "chelsea", "rocket"),
    "random": ("astronaut", "coffee", "chelsea", "rocket"),  # blender_scenes.random_spec.BUILTIN_IMAGES
}
#: The renders are of procedural scenes and public-domain / CC0 photographs: no restriction.
DATASET_LICENCE = ("CC0-1.0", "https://creativecommons.org/publicdomain/zero/1.0/")

_KIND_NAMES = {"fisheye": "fisheye views", "perspective": "pinhole (perspective) views", "chessboard": "chessboards"}

# The standard Croissant 1.0 @context (as mlcroissant writes it).
_CONTEXT = {
    "@language": "en", "@vocab": "https://schema.org/", "citeAs": "cr:citeAs", "column": "cr:column",
    "conformsTo": "dct:conformsTo", "cr": "http://mlcommons.org/croissant/", "rai": "http://mlcommons.org/croissant/RAI/",
    "data": {"@id": "cr:data", "@type": "@json"}, "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/", "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"}, "extract": "cr:extract", "field": "cr:field",
    "fileProperty": "cr:fileProperty", "fileObject": "cr:fileObject", "fileSet": "cr:fileSet", "format": "cr:format",
    "includes": "cr:includes", "isLiveDataset": "cr:isLiveDataset", "jsonPath": "cr:jsonPath", "key": "cr:key",
    "md5": "cr:md5", "parentField": "cr:parentField", "path": "cr:path", "recordSet": "cr:recordSet",
    "references": "cr:references", "regex": "cr:regex", "repeated": "cr:repeated", "replace": "cr:replace",
    "samplingRate": "cr:samplingRate", "sc": "https://schema.org/", "separator": "cr:separator", "source": "cr:source",
    "subField": "cr:subField", "transform": "cr:transform",
}


def _counts(manifest: dict) -> dict:
    counts = {}
    for entry in manifest["files"].values():
        key = (entry["kind"], entry["scene"])
        counts[key] = counts.get(key, 0) + 1
    return counts


def _frame(settings: dict) -> str:
    height = settings.get("height") or settings["size"]
    return f"{settings['size']}" if height == settings["size"] else f"{settings['size']}x{height}"


def _boards_denoised(settings: dict) -> bool:
    """Whether the chessboards were (or a preset's are) rendered with OIDN."""
    own = settings.get("board_denoise")
    return bool(settings.get("denoise")) if own is None else bool(own)


def _preset_settings(settings: dict) -> dict:
    from dataclasses import asdict

    preset = PRESETS.get(settings.get("preset", "default"))
    return asdict(preset.render) if preset else {}


def _denoised(settings: dict) -> str:
    return " with OpenImageDenoise" if settings.get("denoise") else ""


def _devices(manifest: dict) -> str:
    """What rendered the views, from their manifest entries (views from before devices were recorded: the CPU)."""
    devices = sorted({e.get("device", "CPU") for e in manifest["files"].values()})
    named = ["the CPU" if d == "CPU" else f"a GPU ({d})" for d in devices]
    return " and ".join(named) + (" (views by each: `manifest.json` -> `files` -> `device`)" if len(named) > 1 else "")


def _command(settings: dict) -> str:
    twin = settings.get("lens_twin")
    lens = [f"--lens {twin['spec']}"] if twin else []
    fov = [] if twin and twin["spec"].split(":")[0] in ("kb", "ocam") else [f"--fov {_lens_fov(settings):g}"]
    parts = [f"jdr render --out DIR --preset {settings.get('preset', 'default')}",
             f"--scenes {','.join(settings['scenes'])}",
             *([f"--frames {settings['frames']}"] if not isinstance(settings["frames"], dict) else []),
             f"--boards {settings['boards']}", f"--size {_frame(settings)}", *lens, *fov,
             f"--samples {settings['samples']}", f"--board-samples {settings['board_samples']}",
             f"--seed {settings['seed']}"]
    if settings.get("lens_random"):
        parts.append("--lens-random")
    if settings.get("texture_sha256"):
        parts.append("--textures TEXTURES")
    if settings.get("fast"):
        parts.append("--fast")
    if settings.get("device", "auto") != "auto":
        parts.append(f"--device {settings['device']}")
    if _boards_denoised(settings) != _boards_denoised(_preset_settings(settings)):
        parts.append("--board-denoise" if _boards_denoised(settings) else "--no-board-denoise")
    return " ".join(parts)


def _lens_model(settings: dict) -> str:
    twin = settings.get("lens_twin")
    return twin["requested"]["model"] if twin else "equidistant"


def _lens_fov(settings: dict) -> float:
    twin = settings.get("lens_twin")
    return float(twin["requested"].get("fov_deg", settings["fov_deg"])) if twin else float(settings["fov_deg"])


def _lens_sentence(settings: dict) -> str:
    """What the fisheye lens is, in words, for the card."""
    frame = f"{settings['size']} x {settings.get('height') or settings['size']}"
    twin = settings.get("lens_twin")
    if settings.get("lens_random"):
        return (f"a lens drawn for every fisheye view on the {frame} frame (`--lens-random`: equidistant, "
                "equisolid, stereographic or Kannala-Brandt, 150-200 deg, principal point moved by up to 2 % of the "
                "width; each view's entry in `manifest.json` records its lens, `SCENE/maps/NNNN.h5` its exact map)")
    if not twin:
        return (f"an ideal equidistant fisheye of {settings['fov_deg']:g} deg (`r = f theta`, image circle inscribed "
                f"in the {frame} frame)")
    requested = twin["requested"]
    model = _lens_model(settings).replace("_", "-")
    fov = f" of {requested['fov_deg']:g} deg" if "fov_deg" in requested else ""
    how = ("rendered exactly" if twin["fit_residual_px"] == 0 else
           f"rendered through Blender's lens polynomial fitted to it (worst radial error {twin['fit_residual_px']:.3f} "
           f"px in the frame, {twin.get('fit_residual_target_px', 0):.3f} px where the pinhole target samples)")
    shift = twin.get("centre_shift_px", [0, 0])
    centred = "" if max(abs(v) for v in shift) < 1e-9 else \
        f", centred on the frame (the lens's principal point moved by ({shift[0]:.2f}, {shift[1]:.2f}) px)"
    return (f"a {model} fisheye{fov} (`--lens {twin['spec']}`) on a {frame} frame, {how}{centred}, Blender camera "
            f"{twin['camera']}; the analytic map is the rendered lens's exact map")


def _linear_count(manifest: dict) -> int:
    return sum(isinstance(e.get("linear"), dict) for e in manifest["files"].values())


def _citation() -> str:
    from jdr.citations import REFERENCES, bibtex

    return "\n".join(bibtex(REFERENCES[k]) for k in ("jdr", "lan2020thesis", "blender"))


def croissant(root: Path, manifest: dict, manifest_sha: str) -> dict:
    """The Croissant 1.0 JSON-LD description of the dataset in ``root``."""
    settings = manifest["settings"]
    name = f"jdr_{root.resolve().name}"
    distribution = [
        {"@type": "cr:FileObject", "@id": "manifest.json", "name": "manifest.json", "contentUrl": "manifest.json",
         "encodingFormat": "application/json", "sha256": manifest_sha,
         "description": "Settings, versions and the sha256 of every image (jdr-dataset/1)."},
    ]
    if (root / "calibration.h5").is_file():
        distribution.append({"@type": "cr:FileObject", "@id": "calibration.h5", "name": "calibration.h5",
                             "contentUrl": "calibration.h5", "encodingFormat": "application/x-hdf5",
                             "sha256": sha256_file(root / "calibration.h5"),
                             "description": "OpenCV fisheye K, D and the calibrated and analytic reverse maps."})
    for kind, pattern in (("fisheye", "*/fisheye/*.png"), ("perspective", "*/perspective/*.png"),
                          ("chessboard", "chessboards/*.png")):
        distribution.append({"@type": "cr:FileSet", "@id": f"{kind}-images", "name": f"{kind}-images",
                             "description": f"The {_KIND_NAMES[kind]}, 8-bit sRGB PNG.",
                             "encodingFormat": "image/png", "includes": pattern})
    if _linear_count(manifest):
        for kind in ("fisheye", "perspective"):
            distribution.append({"@type": "cr:FileSet", "@id": f"{kind}-linear", "name": f"{kind}-linear",
                                 "description": f"The {_KIND_NAMES[kind]} as scene-linear RGB (Rec.709 primaries), "
                                                "OpenEXR (float16; float32 past its range) from the same render "
                                                "as the PNG.",
                                 "encodingFormat": "image/x-exr", "includes": f"*/{kind}/*.exr"})

    def field(field_id, description, data_type, source_set, prop, regex=None):
        source = {"fileSet": {"@id": source_set}, "extract": {"fileProperty": prop}}
        if regex:
            source["transform"] = {"regex": regex}
        return {"@type": "cr:Field", "@id": f"pairs/{field_id}", "name": field_id, "description": description,
                "dataType": data_type, "source": source}

    record = {"@type": "cr:RecordSet", "@id": "pairs", "name": "pairs",
              "description": "Fisheye views; each has a pinhole view of the same scene, frame and camera pose at "
                             "SCENE/perspective/FRAME.png.",
              "field": [field("scene", "Scene name.", "sc:Text", "fisheye-images", "fullpath",
                              r"^(?:.*/)?([^/]+)/fisheye/[^/]+\.png$"),
                        field("frame", "Frame number (camera pose).", "sc:Text", "fisheye-images", "filename",
                              r"^([0-9]+)\.png$"),
                        field("fisheye", "The fisheye view.", "sc:ImageObject", "fisheye-images", "content")]}
    return {
        "@context": _CONTEXT,
        "@type": "sc:Dataset",
        "name": name,
        "description": (f"Paired {_lens_model(settings)} fisheye ({_lens_fov(settings):g} deg) and "
                        f"{settings['focal_mm']:g} mm "
                        f"pinhole renders of {len(settings['scenes'])} procedural Blender scenes from the same "
                        f"camera poses, with chessboard views for calibration, made by jdr render for benchmarking "
                        "joint demosaicking and rectification."),
        "conformsTo": "http://mlcommons.org/croissant/1.0",
        "license": DATASET_LICENCE[1],
        "version": "1.0.0",
        "datePublished": str(manifest.get("updated", ""))[:10] or None,
        "creator": {"@type": "sc:Organization", "name": "The jdr developers"},
        "citeAs": _citation(),
        "keywords": ["fisheye", "demosaicking", "rectification", "Blender", "benchmark"],
        "distribution": distribution,
        "recordSet": [record],
    }


def _environments(manifest: dict) -> str:
    """The environments that rendered the files, as text (each file's ``env_id`` names one)."""
    found = manifest.get("environments", {})
    if not found:
        return "not recorded (rendered by jdr 0.1.0)."
    texts = []
    for env_id, env in sorted(found.items()):
        packages = ", ".join(f"{k} {v}" for k, v in sorted(env.get("packages", {}).items()) if v)
        texts.append(f"`{env_id}`: Python {env.get('python')} on {env.get('platform')}; {packages}")
    return "; ".join(texts) + "."


def _calibration_sentence(path: Path) -> str:
    """What the calibration file says of itself: boards used, errors, predicted uncertainty."""
    import h5py

    try:
        with h5py.File(path, "r") as handle:
            cal = dict(handle["calibration"].attrs)
            rms = float(handle["calibration/rms"][()])
            trust = dict(handle["uncertainty"].attrs) if "uncertainty" in handle else {}
    except (OSError, KeyError):
        return "present"
    text = (f"{cal.get('boards_used', '?')} of {cal.get('boards', '?')} boards used, reprojection RMS {rms:.3f} px; "
            f"calibrated vs analytic map {float(cal.get('map_rms_px', float('nan'))):.3f} px RMS")
    if trust:
        text += (f"; predicted map error {float(trust['expected_map_error_px']):.3f} px RMS, two halves of the "
                 f"boards {float(trust['cross_validation_px']):.3f} px apart")
    return text


def _texture_cell(scene: str, settings: dict) -> str:
    """The photographs a scene shows and their licences (``--textures`` images: the user's own terms)."""
    if scene == "random" and settings.get("texture_sha256"):
        return f"{len(settings['texture_sha256'])} images of `--textures` (their own licences)"
    if scene in SCENE_TEXTURES:
        return ", ".join(f"{t}: {TEXTURE_LICENCES[t]}" for t in SCENE_TEXTURES[scene])
    return "procedural only"


def _boards_sentence(boards: int, squares, settings: dict) -> str:
    """The chessboards in words (none: a training set, whose lens is known)."""
    if not boards:
        return "and no chessboard views (the lens is known, so its exact map is the calibration)."
    return (f"and {boards} chessboard views ({squares[0]} x {squares[1]}\nsquares of {settings['square_m']:g} m, "
            f"{squares[0] - 1} x {squares[1] - 1} inner corners).")


def _linear_sentence(manifest: dict) -> str:
    count = _linear_count(manifest)
    if not count:
        return ""
    return (f" {count} scene views also have their scene-linear RGB (`NNNN.exr` beside the PNG: Rec.709 "
            "primaries, OpenEXR, from the same render) for `jdr bench --protocol raw`.")


def _datasheet(root: Path, manifest: dict, manifest_sha: str) -> str:
    settings, versions = manifest["settings"], manifest.get("versions", {})
    counts = _counts(manifest)
    scenes = settings["scenes"]
    seconds = sum(float(e.get("seconds", 0)) for e in manifest["files"].values())
    rows = "\n".join(f"| {s} | {counts.get(('fisheye', s), 0)} | {counts.get(('perspective', s), 0)} | "
                     + _texture_cell(s, settings) + " |" for s in scenes)
    boards = counts.get(("chessboard", "chessboards"), 0)
    if not settings.get("boards"):
        calibration = ("none: each pair's exact map lies in `SCENE/maps/NNNN.h5`" if settings.get("lens_random")
                       else "the exact map of the rendered lens (no chessboards; `calibrated` is the same map)")
    elif (root / "calibration.h5").is_file():
        calibration = _calibration_sentence(root / "calibration.h5")
    else:
        calibration = "not yet made: run `jdr calibrate DIR`"
    squares = settings.get('board_squares', [10, 7])
    return f"""# Dataset card: {root.resolve().name}

A dataset made by `jdr render` (jdr {versions.get('jdr', '?')}, Blender {versions.get('bpy', '?')}) for benchmarking
joint demosaicking and rectification of fisheye images. Layout, manifest and calibration file are
described in jdr's documentation (`docs/guide/datasets.md`, "Generating a dataset with Blender").

## Contents

| scene | fisheye views | pinhole views | photographs used as textures (licence) |
|---|---|---|---|
{rows}

{_boards_sentence(boards, squares, settings)} Calibration (`calibration.h5`): {calibration}.
{len(manifest['files'])} images, {seconds:.0f} s of rendering in all.{_linear_sentence(manifest)}

Each pair shares one camera object and pose: {_lens_sentence(settings)}; and a
{settings['focal_mm']:g} mm pinhole on a {settings['sensor_mm']:g} mm sensor. Principal points at
((W - 1) / 2, (H - 1) / 2), 0-based pixel centres.

## How it was made

- Command: `{_command(settings)}` (the preset's settings, recorded in `manifest.json`).
- Cycles on {_devices(manifest)}, {settings['samples']} samples per pixel{_denoised(settings)}
  ({settings['board_samples']} for chessboards, {"with" if _boards_denoised(settings) else "without"} OIDN),
  box pixel filter of width 1, `Standard` view
  transform, fixed seeds (scene seed
  {settings['seed']}), 8-bit sRGB PNG without metadata: the same settings and versions give
  byte-identical files.
- Every setting: `manifest.json` -> `settings`; the camera pose of every view and the true pose of
  every board: `manifest.json` -> `files`.
- Software: {_environments(manifest)}

## Intended use and limits

- For: measuring demosaicking / rectification / denoising methods against a noise-free pinhole
  truth (`jdr bench --data DIR`), and fisheye calibration against the true lens.
- The lens is ideal (no distortion beyond the model, no vignetting, no chromatic aberration) and the
  sensor noise-free: noise is added by the benchmark (Gaussian on the 8-bit image, or
  Poisson-Gaussian on the linear raw mosaic in the raw protocol). Scenes are procedural, not photographs of the
  world, and small in number; results on them need not transfer to real cameras.
- Render noise remains (two seeds of one view differ by about 45-52 dB PSNR), far below sigma = 5.
- Not for training models meant for real images without saying so.
- Real-camera pairs of the same kind: the thesis's York Fisheye Image Rectification Dataset,
  {YORK_URL} (`jdr bench --york DIR`).

## Licence

The renders: {DATASET_LICENCE[0]} ({DATASET_LICENCE[1]}). The scenes are procedural; the photographs
used as textures ship with scikit-image, under the terms listed above. jdr's code is MIT.

## How to cite

```bibtex
{_citation()}```

`jdr cite RESULTS.csv` adds the references of the methods benchmarked on it.

## Integrity

- `manifest.json` sha256: `{manifest_sha}`
- `jdr verify DIR` recomputes every file's sha256 against the manifest; `jdr verify DIR --reference
  OTHER --tolerance 45` compares a regeneration on other hardware image by image (PSNR).
"""


def write_card(root: str | os.PathLike, manifest: dict) -> tuple[Path, Path]:
    """Write ``README.md`` and ``croissant.json`` describing the dataset in ``root``."""
    root = Path(root)
    manifest_path = root / "manifest.json"
    manifest_sha = sha256_file(manifest_path) if manifest_path.is_file() else ""
    readme, meta = root / "README.md", root / "croissant.json"
    with atomic_path(readme) as tmp:
        tmp.write_text(_datasheet(root, manifest, manifest_sha))
    with atomic_path(meta) as tmp:
        tmp.write_text(json.dumps({k: v for k, v in croissant(root, manifest, manifest_sha).items() if v is not None},
                                  indent=1) + "\n")
    return readme, meta
