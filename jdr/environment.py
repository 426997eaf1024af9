"""The software environment that determines a result's numbers.

A bench row's PSNR depends on more than jdr's own code: numpy and SciPy
(interpolation, linear algebra), OpenCV (remap, non-local means, calibration, SSIM),
scikit-image (CIELAB's constants), colour-demosaicing (the demosaickers), numba and
llvmlite (the joint solver's kernels, compiled with ``fastmath``, and CIEDE2000's) and
h5py (maps); a render depends on bpy. :func:`capture` records their exact versions with the
Python version and platform; :func:`environment_id` names such a record by a
short hash, so that a CSV row carries a 12-character id and a sidecar file maps
ids to versions (``jdr bench`` writes ``NAME.env.json`` beside ``NAME.csv``).
"""

from __future__ import annotations

import hashlib
import json
import platform
from importlib.metadata import PackageNotFoundError, version

__all__ = ["PACKAGES", "RENDER_PACKAGES", "capture", "environment_id", "ENV_FORMAT"]

#: Distributions whose versions determine a bench row's numbers (one of the OpenCV
#: distributions is installed; the one found is recorded).
PACKAGES = ("jdr", "numpy", "scipy", "opencv-python-headless|opencv-python|opencv-contrib-python-headless|"
            "opencv-contrib-python", "scikit-image", "colour-demosaicing", "numba", "llvmlite", "h5py")
#: ... and those of a render.
RENDER_PACKAGES = ("bpy",)
#: The ``format`` of an environment sidecar file.
ENV_FORMAT = "jdr-env/1"


def _version_of(alternatives: str) -> tuple[str, str | None]:
    names = alternatives.split("|")
    for name in names:
        try:
            return name, version(name)
        except PackageNotFoundError:
            continue
    return names[0], None


def capture(packages: tuple[str, ...] = PACKAGES) -> dict:
    """The environment of this process: Python, platform and the versions of ``packages``.

    Returns
    -------
    dict
        ``{"python": "3.13.0", "implementation": "CPython", "platform": "Linux-x86_64",
        "packages": {"numpy": "2.3.5", ...}}``; a package that is not installed
        has the version ``None``.
    """
    found = dict(_version_of(name) for name in packages)
    return {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": f"{platform.system()}-{platform.machine()}",
        "packages": found,
    }


def environment_id(environment: dict) -> str:
    """A 12-hex-digit name of an environment record (a hash of its canonical JSON)."""
    text = json.dumps(environment, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]
