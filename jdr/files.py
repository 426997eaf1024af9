"""Files in and out: images, scene-linear OpenEXR, atomic writes and output checks.

The one place where jdr, ``datagen`` and ``benchmark`` read and write files, so
that every command follows the same rules. Images are float arrays in [0, 1]:
``H x W x 3`` RGB or ``H x W`` single channel. Files are written to a temporary
name in the target folder and renamed (:func:`atomic_path`), so an interrupted
or failed write never leaves a file that looks finished; an output path is
checked before any work (:func:`check_output_file`, :func:`check_output_dir`),
so that a refusal costs nothing.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from .errors import JdrInputError

__all__ = ["read_image", "decode_image", "native_messages", "write_image",
           "read_linear", "write_linear", "atomic_path", "check_output_file",
           "check_output_dir", "removed_if_left_empty", "sha256_file", "os_reason", "check_free_space", "LINEAR_SUFFIX"]

#: Scene-linear renders are OpenEXR files beside the PNGs (``NNNN.exr``).
LINEAR_SUFFIX = ".exr"


def sha256_file(path: str | os.PathLike) -> str:
    """The hex sha256 of a file's bytes, read in 1 MiB blocks."""
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left as it was.
    A target that is a folder, or a folder where nothing can be created, raises
    :class:`JdrInputError` before anything is written.
    """
    path = Path(path)
    if path.is_dir():
        raise JdrInputError(f"{path}: is a folder; give a file name")
    suffix = path.suffix if suffix is None else suffix
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=path.parent)
    except OSError as exc:
        raise JdrInputError(f"{path}: cannot write here ({exc.strerror or exc})") from None
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; the result should get the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename not in (None, str(tmp), tmp):
            raise  # another file's error (one the writer read): its own message names it
        raise JdrInputError(f"{path}: cannot write ({os_reason(exc)}); it is left as it was") from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_free_space(path: str | os.PathLike, nbytes: int) -> None:
    """Refuse to start writing ``path`` where its disk lacks room for about ``nbytes``.

    A native writer (HDF5) that meets a full disk mid-file reports it in tracebacks, or crashes;
    checked before, a full disk is one line. The margin is 5 % and 1 MiB.
    """
    path = Path(path)
    try:
        free = shutil.disk_usage(_nearest_existing(path.parent)).free
    except OSError:
        return  # cannot tell: the write itself will say
    need = int(nbytes * 1.05) + (1 << 20)
    if free < need:
        raise JdrInputError(f"{path}: cannot write (No space left on device: {free / 2**20:.1f} MiB free, about "
                            f"{need / 2**20:.1f} MiB needed)")


def os_reason(exc: OSError) -> str:
    """The reason of an ``OSError`` in a few words.

    Its errno's text, also where a library (HDF5) buries the errno in a long message, else the message's
    first line.
    """
    import re

    if exc.errno:
        return os.strerror(exc.errno)
    found = re.search(r"errno = (\d+)", str(exc))
    if found:
        return os.strerror(int(found.group(1)))
    return (str(exc).splitlines() or [type(exc).__name__])[0][:200]


@contextlib.contextmanager
def removed_if_left_empty(folder: str | os.PathLike):
    """Around the work that fills ``folder``.

    On an error, remove the folders this run created if they hold no file, so a refusal after ``mkdir`` leaves
    nothing behind. A file in them (finished work) keeps them all.
    """
    folder = Path(folder).absolute()
    anchor = _nearest_existing(folder)
    top = None if anchor == folder else anchor / folder.relative_to(anchor).parts[0]  # the first folder made
    try:
        yield
    except BaseException:
        if top is not None and top.is_dir() and not any(not p.is_dir() or p.is_symlink() for p in top.rglob("*")):
            shutil.rmtree(top, ignore_errors=True)
        raise


def _nearest_existing(path: Path) -> Path:
    probe = path.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def _check_writable_folder(path: Path, target: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a folder we can create files in."""
    anchor = _nearest_existing(path)
    if not anchor.is_dir():
        raise JdrInputError(f"{target}: cannot be created, {anchor} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".jdr-write-test.", dir=anchor)
    except OSError as exc:
        raise JdrInputError(f"{target}: cannot write in {anchor} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike, *, suffixes: tuple[str, ...] | None = None) -> Path:
    """Check, before any work, that ``path`` can be written as a file; return it as a Path.

    Refuses a path that is an existing folder, lies under a regular file, sits in
    a folder where no file can be created, or (with ``suffixes``) has another
    extension. Creates nothing.
    """
    path = Path(path)
    if path.is_dir():
        raise JdrInputError(f"{path}: is a folder; give a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise JdrInputError(f"{path}: output must be one of {', '.join(suffixes)}")
    if path.exists() and not path.is_file():
        raise JdrInputError(f"{path}: exists and is not a regular file")
    _check_writable_folder(path.parent, path)
    return path


def check_output_dir(path: str | os.PathLike) -> Path:
    """Check, before any work, that ``path`` can be a folder of outputs (existing or to be made)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise JdrInputError(f"{path}: exists and is not a folder")
    _check_writable_folder(path, path)
    return path


def _check_input_file(path: Path, what: str = "file") -> None:
    if path.is_dir():
        raise JdrInputError(f"{path}: is a folder, not a {what}")
    if not path.exists():
        raise JdrInputError(f"{path}: no such {what}")
    if not path.is_file():
        raise JdrInputError(f"{path}: not a regular file")


@contextlib.contextmanager
def native_messages():
    """Catch what C libraries (libpng, libjpeg, LibRaw, OpenCV's logger) print on the process's stderr.

    Yields a list that holds, after the block, the lines they wrote: a decoder's
    complaint becomes part of jdr's one-line error (or a refusal of a truncated
    file it decoded anyway) instead of noise before it.
    """
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr: nothing to catch
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(line.strip() for line in sink.read().decode(errors="replace").splitlines() if line.strip())


#: What libjpeg and libpng say when they decode a cut-off or damaged file but still return pixels.
_DAMAGED = ("premature end", "corrupt", "unexpected end", "incomplete", "crc error", "extraneous bytes")


def decode_image(path: str | os.PathLike, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """``cv2.imdecode`` of a file's bytes, refusing what the decoder could not read whole.

    Raises
    ------
    JdrInputError
        A missing, unreadable, corrupt or truncated file (a JPEG cut short decodes
        with its end filled grey; libjpeg's warning makes it a refusal here).
    """
    path = Path(path)
    _check_input_file(path)
    if path.suffix.lower() in HEIF_SUFFIXES:
        return _decode_heif(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise JdrInputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    with native_messages() as said:
        image = cv2.imdecode(data, flags) if data.size else None
    complaint = "; ".join(said)[:120]
    if image is None:
        raise JdrInputError(f"{path}: not a readable image (corrupt or unknown format"
                            + (f": {complaint})" if complaint else ")"))
    if any(word in complaint.lower() for word in _DAMAGED):
        raise JdrInputError(f"{path}: a damaged or truncated image ({complaint})")
    return image


#: HEIF files (most phones' and some action cameras' photos), read by pillow-heif (the ``heif`` extra):
#: OpenCV has no HEIF decoder.
HEIF_SUFFIXES = (".heic", ".heif", ".hif")


def _decode_heif(path: Path) -> np.ndarray:
    """A HEIF photo as OpenCV would give it (BGR order, 8 or 16 bit), upright.

    libheif applies the file's rotation and mirroring, and pillow-heif its EXIF orientation, on decoding.
    """
    try:
        import pillow_heif
    except ImportError:
        raise JdrInputError(f"{path}: reading HEIF needs pillow-heif: pip install -e '.[heif]'") from None
    try:
        image = np.asarray(pillow_heif.open_heif(path, convert_hdr_to_8bit=False))
    except Exception as exc:  # libheif's errors are of several kinds
        raise JdrInputError(f"{path}: not a readable HEIF image ({' '.join(str(exc).split())[:120]})") from None
    if image.ndim == 3 and image.shape[2] >= 3:
        image = image[..., [2, 1, 0, 3][:image.shape[2]]]
    return np.ascontiguousarray(image)


def read_image(path: str | os.PathLike, *, drop_alpha: bool = True) -> np.ndarray:
    """Read an 8- or 16-bit image as float in [0, 1] (RGB channel order).

    With ``drop_alpha`` (the default) a fourth channel is dropped; otherwise the
    image keeps all its channels (RGBA order), so callers can refuse it.

    Raises
    ------
    JdrInputError
        If the file is missing or cannot be decoded.
    """
    return image_to_float(decode_image(path), path, drop_alpha=drop_alpha)


def image_to_float(image: np.ndarray, path: str | os.PathLike, *, drop_alpha: bool = True) -> np.ndarray:
    """A decoded 8- or 16-bit image (OpenCV's BGR order) as float32 in [0, 1], RGB (:func:`read_image`).

    ``path`` names the file in the error for another pixel type.
    """
    if image.dtype == np.uint8:
        scale = 255.0
    elif image.dtype == np.uint16:
        scale = 65535.0
    else:
        raise JdrInputError(f"{path}: unsupported pixel type {image.dtype} (want 8 or 16 bit)")
    if image.ndim == 3:
        if image.shape[2] == 4 and drop_alpha:
            image = image[..., :3]
        order = [2, 1, 0, 3][:image.shape[2]] if image.shape[2] in (3, 4) else slice(None)
        image = np.ascontiguousarray(image[..., order])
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
    try:
        with atomic_path(path) as tmp:
            buffer.tofile(tmp)
    except OSError as exc:
        raise JdrInputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path


def read_linear(path: str | os.PathLike) -> np.ndarray:
    """Read a scene-linear RGB OpenEXR image (Rec.709 primaries) as float32 ``H x W x 3``.

    Values are not clipped: highlights above 1 stay, as the renderer wrote them.

    Raises
    ------
    JdrInputError
        Missing or unreadable file, channels other than R, G, B (an alpha channel
        is dropped), or any NaN, infinite or negative value.
    """
    import OpenEXR

    path = Path(path)
    _check_input_file(path)
    try:
        with OpenEXR.File(str(path), separate_channels=True) as exr:
            channels = {name: np.asarray(channel.pixels) for name, channel in exr.channels().items()}
    except Exception as exc:  # the bindings raise RuntimeError/ValueError for damaged files
        raise JdrInputError(f"{path}: not a readable OpenEXR image ({' '.join(str(exc).split())[:120]})") from None
    if not {"R", "G", "B"} <= set(channels) or set(channels) - {"R", "G", "B", "A"}:
        raise JdrInputError(f"{path}: a linear render must hold R, G and B channels, this one holds "
                            f"{', '.join(sorted(channels)) or 'none'}")
    rgb = np.stack([channels[c].astype(np.float32) for c in "RGB"], axis=-1)
    if not np.isfinite(rgb).all():
        raise JdrInputError(f"{path}: holds {int(rgb.size - np.isfinite(rgb).sum())} NaN or infinite values")
    if rgb.min() < 0:
        raise JdrInputError(f"{path}: holds negative values (down to {float(rgb.min()):.4g}); scene-linear "
                            "light is >= 0")
    return rgb


def write_linear(path: str | os.PathLike, rgb: np.ndarray, *, half: bool = True) -> Path:
    """Write scene-linear RGB as OpenEXR (ZIP, float16 or float32), atomically.

    With ``half``, float16 unless a value exceeds its range (65504; a light source
    seen directly), then float32 for that file.

    The header holds only what OpenEXR requires plus the Rec.709 chromaticities,
    no dates or render times, so identical pixels give byte-identical files.
    """
    import OpenEXR

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise JdrInputError(f"{path}: a linear image is H x W x 3, got shape {rgb.shape}")
    if not np.isfinite(rgb).all():
        raise JdrInputError(f"{path}: refusing to write NaN or infinite values")
    # float16 ends at 65504: a light source seen directly can be brighter, and would become infinite
    half = half and float(np.max(rgb, initial=0.0)) <= float(np.finfo(np.float16).max)
    dtype = np.float16 if half else np.float32
    channels = {c: np.ascontiguousarray(rgb[..., i].astype(dtype)) for i, c in enumerate("RGB")}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "chromaticities": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)}
    path = Path(path)
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, channels) as exr:
            exr.write(str(tmp))
    return path
