"""The ``photo`` protocol: a demosaicked fisheye photo in, the rectified photo out.

Most fisheye cameras give a JPEG, not a mosaic, and ``jdr rectify`` resamples such a photo
(:func:`jdr.photos.rectify_photo`). This protocol scores that path on the same pairs and noise
as the thesis's ``srgb`` protocol: the input is the fisheye render itself in sRGB (every pixel
all three colours, as a camera's JPEG has after its own demosaicking) with white Gaussian
noise of ``sigma / 255`` on each colour, seeded by (seed, scene/frame, sigma) as the mosaic's
is; the truth is the pinhole render. Its methods are photo pipelines,
``photo[interpolation=..., antialias=..., denoise=...]`` (:data:`jdr.photos.PHOTO_OPTIONS`),
and only they: a mosaic method has no mosaic to read here. At sigma 0 a ``denoise`` option
runs nothing (the photo is clean; the row is the pipeline without it).

The protocol's rows stand in their own groups on the leaderboard ("photo, sigma = ..."): they
answer what a demosaicked photo gives, an upper bound for the mosaic methods at sigma 0 (they
start from the full colour the mosaic lost) and the resampling a JPEG user can choose.

Part of ``jdr bench`` (:mod:`benchmark.bench`).
"""

from __future__ import annotations

import numpy as np

from jdr.errors import JdrInputError
from jdr.noise import awgn

__all__ = ["PHOTO", "PHOTO_METHODS", "photo_options", "check_protocol_methods", "noisy_photo", "rectify_photo_spec",
           "warm_photo"]

#: The name of a photo pipeline in a method spec and in the rows.
PHOTO = "photo"
#: What ``jdr bench --protocol photo`` runs without ``--methods``.
PHOTO_METHODS = ("photo[antialias=false]", "photo", "photo[interpolation=cubic]", "photo[interpolation=lanczos]",
                 "photo[denoise=nlm]", "photo[denoise=ffdnet]")


def photo_options(params: dict, label: str) -> dict:
    """A ``photo[...]`` spec's options, checked, with the defaults filled in (one line naming ``label``)."""
    from jdr.photos import check_photo_options  # OpenCV: loaded when a photo spec is first parsed

    return check_photo_options(params, label=f"method '{label}'")


def check_protocol_methods(protocol: str, names) -> None:
    """Photo pipelines under the photo protocol, mosaic methods under the others (else one line)."""
    names = list(names)
    if protocol == PHOTO:
        other = [n for n in names if n != PHOTO]
        if other:
            raise JdrInputError(f"--protocol photo runs photo pipelines (photo[interpolation=...,antialias=...,"
                                f"denoise=...]); '{other[0]}' reads a mosaic, which this protocol does not give")
    elif PHOTO in names:
        raise JdrInputError("a photo pipeline rectifies a demosaicked photo: run it with --protocol photo, "
                            f"not the {protocol} protocol's mosaic")


def noisy_photo(pair, sigma: float, seed: int) -> np.ndarray:
    """The protocol's input: the fisheye render with the seeded white noise of (seed, scene/frame, sigma)."""
    return awgn(pair.fisheye, sigma, seed, image_id=f"{pair.scene}/{pair.frame}")


def rectify_photo_spec(params: dict, photo: np.ndarray, rmap, *, sigma: float) -> np.ndarray:
    """Run a photo pipeline of checked ``params`` (:func:`photo_options`) on ``photo`` through ``rmap``."""
    from jdr.photos import rectify_photo

    options = dict(params)
    if sigma <= 0:
        options["denoise"] = "none"
    return rectify_photo(photo, rmap.map_x, rmap.map_y, sigma=sigma if sigma > 0 else None, **options)


def warm_photo(params: dict) -> None:
    """Load what the pipeline's denoiser needs (PyTorch and FFDNet's weights, or OpenCV's NLM) before it is timed."""
    import jdr

    denoiser = params.get("denoise", "none")
    if denoiser != "none":
        entry, _ = jdr.get_method(denoiser).routed({})
        entry.warm()
