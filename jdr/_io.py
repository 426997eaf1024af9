"""Image reading and atomic writing.

Images are float arrays in [0, 1]: ``H x W x 3`` RGB or ``H x W`` single channel.
Files are written to a temporary name in the target folder and renamed, so an
interrupted or failed write never leaves a file that looks finished.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from .errors import JdrInputError

__all__ = ["read_image", "write_image", "atomic_path"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; the result should get the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an 8- or 16-bit image as float in [0, 1] (RGB channel order).

    Raises
    ------
    JdrInputError
        If the file is missing or cannot be decoded.
    """
    path = Path(path)
    if not path.is_file():
        raise JdrInputError(f"{path}: no such file")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise JdrInputError(f"{path}: not a readable image (corrupt or unknown format)")
    if image.dtype == np.uint8:
        scale = 255.0
    elif image.dtype == np.uint16:
        scale = 65535.0
    else:
        raise JdrInputError(f"{path}: unsupported pixel type {image.dtype} (want 8 or 16 bit)")
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = image[..., :3]
        image = np.ascontiguousarray(image[..., ::-1])
    return image.astype(np.float32) / np.float32(scale)


def write_image(path: str | os.PathLike, image: np.ndarray, *, bit_depth: int = 8) -> Path:
    """Write a float image in [0, 1] losslessly (PNG), atomically.

    Parameters
    ----------
    path : path-like
        Target file; its extension picks the format (``.png`` recommended).
    image : ndarray
        ``H x W`` or ``H x W x 3`` (RGB) float image; values are clipped to [0, 1].
    bit_depth : {8, 16}
        Quantisation of the stored file.
    """
    if bit_depth not in (8, 16):
        raise JdrInputError(f"bit depth must be 8 or 16, got {bit_depth}")
    image = np.asarray(image)
    if image.ndim == 3:
        image = image[..., ::-1]
    scale, dtype = (255.0, np.uint8) if bit_depth == 8 else (65535.0, np.uint16)
    quantised = np.round(np.clip(image, 0.0, 1.0) * scale).astype(dtype)
    path = Path(path)
    ok, buffer = cv2.imencode(path.suffix or ".png", np.ascontiguousarray(quantised))
    if not ok:
        raise JdrInputError(f"{path}: cannot encode an image with this extension")
    with atomic_path(path) as tmp:
        buffer.tofile(tmp)
    return path
