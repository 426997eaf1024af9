"""The ``jdr`` command.

Subcommands of the library live here (``rectify``, ``mosaic``, ``methods``);
others (``render``, ``calibrate``, ``bench`` ...) are contributed by the
``datagen`` and ``benchmark`` packages through the ``jdr.commands`` entry-point
group, so the library never imports them. An entry point names a function
``register(subparsers)`` that adds its parsers and sets ``handler``.

Bad input ends with one line on stderr, ``jdr CMD: error: FILE: problem``, and
exit status 2; outputs are written to a temporary name and renamed.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from . import __version__
from .cameras import LENS_GRAMMAR
from .cfa import PATTERNS, check_pattern, mosaic
from .errors import JdrInputError
from .files import check_output_file, read_image, write_image
from .maps import MAX_SIZE, check_map, read_map, smaller_frame
from .methods import MethodOutputError, default_timeout, get_method, methods, rectify
from .methods._options import option_value, split_method_spec
from .noise import NOISE_GRAMMAR, awgn

__all__ = ["main", "build_parser"]

_WRITABLE = (".png", ".tif", ".tiff", ".bmp")
#: Camera raw files read through LibRaw (:func:`jdr.dng.read_raw`).
RAW_SUFFIXES = (".dng", ".nef", ".cr2", ".cr3", ".arw", ".raf", ".orf", ".rw2", ".pef", ".srw")


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parse_params(items: list[str]) -> dict:
    params = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise JdrInputError(f"--param wants KEY=VALUE, got '{item}'")
        params[key] = option_value(value)
    return params


def _read_bayer(path: Path, decoded: np.ndarray | None = None) -> np.ndarray:
    """The mosaic of ``path`` (or of its already ``decoded`` pixels), checked: one channel, even sides."""
    from .files import image_to_float

    bayer = read_image(path, drop_alpha=False) if decoded is None else image_to_float(decoded, path, drop_alpha=False)
    if bayer.ndim != 2:
        raise JdrInputError(f"{path}: a Bayer mosaic has one channel, this image has {bayer.shape[2]}")
    if bayer.shape[0] % 2 or bayer.shape[1] % 2:
        raise JdrInputError(f"{path}: Bayer mosaic size must be even, got {bayer.shape[1]} x {bayer.shape[0]}")
    return bayer


def _watchdog(seconds: float, what: str, command: str) -> threading.Timer:
    """End the process with one line and exit status 2 if ``what`` has not finished in ``seconds``.

    A thread, not an exception: a method stuck in native code never returns to
    Python to receive one. Outputs are written only after the method returns, so
    nothing half-written is left behind.
    """
    end = os._exit  # bound now: a method may not replace it

    def expire():
        sys.stderr.write(f"jdr {command}: error: {what} timed out after {seconds:g} s (--timeout)\n")
        sys.stderr.flush()
        end(2)

    timer = threading.Timer(seconds, expire)
    timer.daemon = True
    timer.start()
    return timer


class _ProcessExitCalled(Exception):
    pass


@contextlib.contextmanager
def _no_process_exit():
    """While a method runs, ``os._exit`` raises instead of ending ``jdr`` silently with no output."""
    original = os._exit

    def refuse(code):
        raise _ProcessExitCalled(f"it called os._exit({code!r})")

    os._exit = refuse
    try:
        yield
    finally:
        os._exit = original


def _check_timeout(value: float | None) -> float | None:
    if value is not None and not (np.isfinite(value) and value > 0):
        raise JdrInputError(f"--timeout must be a number of seconds > 0, got {value:g}")
    return value


def _cmd_rectify(args) -> int:
    if Path(args.bayer).is_dir():
        return _rectify_folder(args)
    out = check_output_file(args.out, suffixes=_WRITABLE)
    if Path(args.bayer).exists() and out.resolve() == Path(args.bayer).resolve():
        raise JdrInputError(f"{out}: is the input; choose another --out (an input is never overwritten)")
    rgb, told = _rectify_file(args, Path(args.bayer), read_map(args.map, kind=args.map_kind))
    write_image(out, rgb, bit_depth=args.depth)
    print(f"wrote {out} ({rgb.shape[1]} x {rgb.shape[0]}, {told})")
    return 0


#: What a folder of inputs for ``jdr rectify DIR`` holds.
_FOLDER_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".jpe", ".jfif", ".bmp", ".webp") + RAW_SUFFIXES


def _rectify_folder(args) -> int:
    """``jdr rectify DIR --out DIR2``: every image of DIR, resumable (done outputs are kept), inputs never touched."""
    from .files import check_output_dir

    source = Path(args.bayer)
    if Path(args.out).suffix.lower() in _WRITABLE:
        raise JdrInputError(f"{source}: is a folder of inputs; --out must be a folder too, not the file {args.out}")
    target = check_output_dir(args.out)
    if target.resolve() == source.resolve() or source.resolve() in target.resolve().parents:
        raise JdrInputError(f"{target}: lies in the input folder {source}; choose another --out (inputs are never "
                            "overwritten)")
    files = sorted(p for p in source.iterdir() if p.is_file() and p.suffix.lower() in _FOLDER_SUFFIXES)
    if not files:
        raise JdrInputError(f"{source}: no images ({', '.join(_FOLDER_SUFFIXES[:5])} ...)")
    outputs = [target / f"{p.stem}.png" for p in files]
    clash = len({o.name for o in outputs}) != len(outputs)
    if clash:
        outputs = [target / f"{p.name}.png" for p in files]  # photo.jpg and photo.png both in: keep the suffix
    rmap = read_map(args.map, kind=args.map_kind)
    todo = [(p, o) for p, o in zip(files, outputs) if not o.is_file()]
    target.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    for path, out in tqdm(todo, desc="jdr rectify", unit="image", disable=not sys.stderr.isatty()):
        rgb, _ = _rectify_file(args, path, rmap)
        write_image(out, rgb, bit_depth=args.depth)
    print(f"wrote {len(todo)} image(s) to {target}" + (f" ({len(files) - len(todo)} already there, kept)"
                                                        if len(todo) < len(files) else ""))
    return 0


def _rectify_file(args, path: Path, rmap) -> tuple[np.ndarray, str]:
    """One input through the map: a photo resampled, or a mosaic or raw file through ``--method``."""
    from .photos import LOSSY_SUFFIXES, input_kind

    suffix, decoded = path.suffix.lower(), None
    if suffix not in RAW_SUFFIXES:
        channels = 3  # a photo whatever its channels: no need to decode it twice to count them
        if not (args.input == "photo" or (suffix in LOSSY_SUFFIXES and args.input != "mosaic")):
            from .files import decode_image

            decoded = decode_image(path)  # kept: a mosaic is read from it
            channels = 1 if decoded.ndim == 2 else decoded.shape[2]
        if input_kind(path, channels, args.input) == "photo":
            return _rectify_photo(args, path, rmap)
    elif args.input == "photo":
        raise JdrInputError(f"{path}: a camera raw file is a mosaic, not a photo; leave --input out")
    for name in ("interpolation", "denoise"):
        if getattr(args, name) is not None:
            raise JdrInputError(f"--{name} is for photos; {path} is a mosaic: its method's options go in --param")
    if args.no_antialias:
        raise JdrInputError(f"--no-antialias is for photos; {path} is a mosaic")
    return _rectify_mosaic(args, path, rmap, decoded)


def _rectify_photo(args, path: Path, rmap) -> tuple[np.ndarray, str]:
    from .photos import read_photo, rectify_photo

    if args.method is not None or args.param:
        raise JdrInputError(f"{path}: is a photo (already demosaicked); --method and --param are for mosaics: "
                            "choose --interpolation and --denoise (or --input mosaic for a one-channel mosaic)")
    if args.noise is not None:
        raise JdrInputError(f"--noise describes a raw file's sensor noise; {path} is a photo (its noise: --sigma)")
    if args.pattern is not None:
        raise JdrInputError(f"{path}: is a photo; --pattern describes a mosaic (--input mosaic for a one-channel one)")
    photo = read_photo(path)
    _check_frame(args, path, rmap, photo.shape[:2], "photo")
    interpolation, denoise = args.interpolation or "linear", args.denoise or "none"
    rgb = rectify_photo(photo, rmap.map_x, rmap.map_y, interpolation=interpolation, antialias=not args.no_antialias,
                        denoise=denoise, sigma=args.sigma)
    told = f"photo, {interpolation}{'' if args.no_antialias else ', anti-aliased'}" + \
        (f", {denoise} at sigma {args.sigma:g}" if denoise != "none" else "")
    return rgb, told


def _check_frame(args, path: Path, rmap, shape, what: str) -> None:
    """The map is of this frame (validated where the file names are known, so errors name them)."""
    if rmap.sensor_shape is not None and tuple(rmap.sensor_shape) != tuple(shape):
        raise JdrInputError(f"{args.map}: the map is of a {rmap.sensor_shape[1]} x {rmap.sensor_shape[0]} frame, "
                            f"the {what} {path} is {shape[1]} x {shape[0]}")
    check_map(rmap.map_x, rmap.map_y, shape, source=str(args.map))
    smaller = smaller_frame(rmap.map_x, rmap.map_y, shape) if rmap.sensor_shape is None else None
    if smaller is not None:
        print(f"jdr rectify: warning: {args.map}: its values stay inside the top-left {smaller[0]} x {smaller[1]} px "
              f"of the {shape[1]} x {shape[0]} {what} {path}: a map of a smaller frame?", file=sys.stderr)


def _rectify_mosaic(args, path: Path, rmap, decoded: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    timeout = _check_timeout(args.timeout)
    method = args.method or "bilinear"
    name, params = split_method_spec(method)  # 'joint[config=local]', as jdr bench names it
    extra = _parse_params(args.param)
    twice = sorted(set(params) & set(extra))
    if twice:
        raise JdrInputError(f"--method '{method}' and --param both set {', '.join(twice)}")
    params.update(extra)
    entry = get_method(name)
    entry.validate_options(params, command_line=True, label=method)
    if args.sigma is not None and not (np.isfinite(args.sigma) and args.sigma >= 0):
        raise JdrInputError(f"--sigma must be a finite number >= 0, got {args.sigma:g}")
    raw, noise = None, None
    if path.suffix.lower() in RAW_SUFFIXES:
        from .dng import read_raw

        raw = read_raw(path)
        if args.pattern is not None and check_pattern(args.pattern) != raw.pattern:
            raise JdrInputError(f"{path}: the file's CFA pattern is {raw.pattern}, not --pattern {args.pattern}")
        pattern, bayer = raw.pattern, raw.bayer
        noise = _raw_noise(args, bayer)
    else:
        if args.noise is not None:
            raise JdrInputError("--noise describes a raw file's sensor noise (.dng and other raw files); for an "
                                "image mosaic give --sigma")
        pattern = check_pattern(args.pattern or "RGGB")
        bayer = _read_bayer(path, decoded)
    _check_frame(args, path, rmap, bayer.shape, "mosaic")
    timer = _watchdog(timeout or default_timeout(rmap.shape), f"method '{method}'", "rectify")
    try:
        with _no_process_exit():
            rgb = rectify(bayer, rmap.map_x, rmap.map_y, method=name, pattern=pattern, sigma=args.sigma,
                          noise=noise, **params)
    except (JdrInputError, MethodOutputError):
        raise
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a method's own failure, sys.exit included: one line, nothing written
        what = f"called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else f"{type(exc).__name__}: {exc}"
        raise JdrInputError(f"method '{method}' failed: {' '.join(what.split())[:300]}") from None
    finally:
        timer.cancel()
    if raw is not None:  # the camera's raw RGB through the ISP, with the file's white balance and matrix
        rgb = raw.process(rgb)
    return rgb, f"method {method}" + (f", noise {noise.spec}" if noise is not None else "")


def _raw_noise(args, bayer):
    """The raw file's noise: ``--noise`` (a profile or pg:...), or by default estimated from the mosaic.

    ``--noise none`` or ``--sigma`` gives none (methods then use sigma or estimate it themselves).
    """
    from .noise import PoissonGaussian, estimate_poisson_gaussian, parse_noise

    if args.noise is not None and args.sigma is not None:
        raise JdrInputError("give --noise or --sigma, not both")
    if args.sigma is not None or (args.noise or "").lower() == "none":
        return None
    if args.noise is not None and args.noise.lower() != "auto":
        return parse_noise(args.noise)
    try:
        a, b = estimate_poisson_gaussian(bayer)
    except JdrInputError:
        return None
    return PoissonGaussian(a, b, 0)


def _cmd_mosaic(args) -> int:
    out = check_output_file(args.out, suffixes=_WRITABLE + (".dng",))
    pattern = check_pattern(args.pattern)
    if not (np.isfinite(args.sigma) and args.sigma >= 0):
        raise JdrInputError(f"--sigma must be a finite number >= 0, got {args.sigma:g}")
    if args.seed < 0:
        raise JdrInputError(f"--seed must be >= 0, got {args.seed}")
    linear = Path(args.rgb).suffix.lower() == ".exr"
    if (args.noise is not None or out.suffix.lower() == ".dng") and not linear:
        raise JdrInputError(f"{args.rgb}: --noise and .dng output need a scene-linear OpenEXR input (the raw "
                            "protocol's camera works on linear light)")
    if linear:
        return _mosaic_linear(args, out, pattern)
    rgb = read_image(args.rgb)
    if rgb.ndim != 3:
        raise JdrInputError(f"{args.rgb}: expected an RGB image, got a single-channel one")
    if rgb.shape[0] % 2 or rgb.shape[1] % 2:
        raise JdrInputError(f"{args.rgb}: image size must be even for a Bayer mosaic, "
                            f"got {rgb.shape[1]} x {rgb.shape[0]}")
    bayer = awgn(mosaic(rgb, pattern), args.sigma, args.seed, image_id=args.image_id or Path(args.rgb).stem)
    write_image(out, bayer, bit_depth=args.depth)
    print(f"wrote {out} ({pattern}, sigma {args.sigma:g}, seed {args.seed})")
    return 0


def _mosaic_linear(args, out: Path, pattern: str) -> int:
    """A linear render as a camera records it.

    Raw RGB (:meth:`jdr.isp.CameraColour.unprocess`), mosaicked, Poisson-Gaussian noise, quantised; written as a
    DNG or a 16-bit mosaic.
    """
    from .files import read_linear
    from .isp import DEFAULT_CAMERA
    from .noise import PoissonGaussian, parse_noise, poisson_gaussian

    if args.sigma:
        raise JdrInputError("--sigma is Gaussian noise on 8-bit images; a linear input takes --noise PROFILE")
    noise = parse_noise(args.noise) if args.noise is not None else PoissonGaussian(0.0, 0.0, 12)
    linear = read_linear(args.rgb)
    if linear.shape[0] % 2 or linear.shape[1] % 2:
        raise JdrInputError(f"{args.rgb}: image size must be even for a Bayer mosaic, "
                            f"got {linear.shape[1]} x {linear.shape[0]}")
    raw = poisson_gaussian(mosaic(DEFAULT_CAMERA.unprocess(linear), pattern), noise, args.seed,
                           image_id=args.image_id or Path(args.rgb).stem)
    if out.suffix.lower() == ".dng":
        from .dng import write_dng

        write_dng(out, raw, pattern=pattern, bits=noise.bits or 16, camera=DEFAULT_CAMERA)
    else:
        write_image(out, raw, bit_depth=16)
    print(f"wrote {out} ({pattern}, noise {noise.spec}, seed {args.seed}, camera {DEFAULT_CAMERA.name})")
    return 0


def _cmd_map(args) -> int:
    from .cameras import parse_lens, parse_size
    from .maps import lens_map, write_map

    out = check_output_file(args.out, suffixes=(".h5", ".hdf5", ".mat"))
    for name in ("focal_mm", "sensor_mm"):
        value = getattr(args, name)
        if value is not None and not (np.isfinite(value) and value > 0):
            raise JdrInputError(f"--{name.replace('_', '-')} must be a number > 0, got {value:g}")
    size = parse_size(args.size) if args.size else None
    lens = parse_lens(args.lens, size, fov_deg=args.fov, sensor_mm=args.sensor_mm)
    width, height = lens.size
    if args.fit is not None:
        from .maps import fit_focal_mm

        if args.focal_mm is not None:
            raise JdrInputError("--fit chooses the focal length; leave --focal-mm out")
        args.focal_mm = fit_focal_mm(lens, balance=args.fit, sensor_mm=args.sensor_mm)
    elif args.focal_mm is None:
        args.focal_mm = 16.0
    need_gib = width * height * 88 / 2 ** 30  # building a map takes 88 bytes a pixel at its peak (tracemalloc)
    if max(width, height) > MAX_SIZE and not args.allow_large:
        raise JdrInputError(f"--size {width}x{height} is above the limit of {MAX_SIZE} px a side (building the map "
                            f"needs about {need_gib:.1f} GiB); add --allow-large to make it anyway")
    try:
        rmap = lens_map(lens, focal_mm=args.focal_mm, sensor_mm=args.sensor_mm)
    except MemoryError:
        raise JdrInputError(f"--size {width}x{height}: not enough memory to build the map (about "
                            f"{need_gib:.1f} GiB)") from None
    valid = rmap.mask()
    if not valid.any():
        raise JdrInputError(f"lens '{args.lens}': no pixel of the {args.focal_mm:g} mm target falls inside the "
                            "lens's image")
    write_map(out, rmap)
    from .cameras import Pinhole

    view = Pinhole(width, args.focal_mm, args.sensor_mm, height=height)
    diagonal = np.rad2deg(2 * np.arctan(np.hypot(width, height) / 2 / view.focal_px))
    fitted = f"fitted at balance {args.fit:g}: " if args.fit is not None else ""
    print(f"wrote {out} ({width} x {height}, {lens!r}; {fitted}{args.focal_mm:.3g} mm / {args.sensor_mm:g} mm "
          f"target, {view.fov_deg:.1f} deg across, {diagonal:.1f} deg diagonal, {valid.mean():.1%} of it valid)")
    return 0


def _cmd_methods(args) -> int:
    for name in methods(include_unavailable=True):
        entry = get_method(name, usable=False)
        if entry.unavailable:
            print(f"{name:12s} (unavailable: {entry.unavailable}) {entry.description}")
            continue
        params = ", ".join(entry.parameters())
        aliases = "".join(f"; {name}[{a.option}={a.value},...] is {a.target.name}[...]" for a in entry.aliases)
        print(f"{name:12s} {entry.description}" + (f"  [params: {params}{aliases}]" if params else ""))
    return 0


#: The commands this module defines: for them (and ``--version``) no other package's parsers are built.
CORE_COMMANDS = ("rectify", "mosaic", "map", "methods")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``jdr`` command's parser, with the commands that datagen and benchmark add through entry points.

    With ``command`` one of :data:`CORE_COMMANDS`, the entry points are not loaded (their
    modules import what their commands need: seconds that ``jdr methods`` need not pay).
    """
    parser = _Parser(prog="jdr", description="Joint demosaicking and rectification of fisheye images.")
    parser.add_argument("--version", action="version", version=f"jdr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("rectify", help="demosaick and rectify a Bayer image, or rectify a photo (or a folder)")
    p.add_argument("bayer", metavar="INPUT",
                   help="a single-channel Bayer mosaic (PNG/TIFF, 8 or 16 bit), a camera raw file (.dng ...: CFA, "
                        "levels and white balance from the file; output through its ISP), a photo (JPEG, or any "
                        "3-channel image: resampled, EXIF orientation applied), or a folder of them (--out a folder)")
    p.add_argument("--input", choices=["auto", "mosaic", "photo"], default="auto",
                   help="what INPUT is: auto (a JPEG or colour image is a photo, a one-channel PNG/TIFF a mosaic), "
                        "mosaic, or photo (a one-channel photo rectifies as gray)")
    p.add_argument("--interpolation", choices=["linear", "cubic", "lanczos", "nearest"],
                   help="a photo's resampling (default linear)")
    p.add_argument("--no-antialias", action="store_true",
                   help="a photo: plain interpolation where the map minifies (default: low-passed to the footprint)")
    p.add_argument("--denoise", choices=["none", "nlm", "ffdnet"],
                   help="a photo: denoise before resampling, told --sigma (default none)")
    p.add_argument("--map", required=True, help="reverse map (.h5 or York .mat)")
    p.add_argument("--map-kind", choices=["analytic", "calibrated"], help="which map of a multi-map .h5")
    p.add_argument("--method",
                   help="a mosaic's method: a name from 'jdr methods', with options as jdr bench names them, e.g. "
                        "'joint[config=local]' (default: bilinear)")
    p.add_argument("--pattern", help=f"Bayer pattern: {', '.join(PATTERNS)} (default: RGGB; a raw file's own)")
    p.add_argument("--sigma", type=float, help="noise level in 8-bit units, for methods that use it")
    p.add_argument("--noise", help=f"a raw file's sensor noise: {NOISE_GRAMMAR}, auto (estimated from the mosaic; "
                                   "the default) or none")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a method option (repeatable)")
    p.add_argument("--depth", type=int, choices=[8, 16], default=8, help="output bit depth (default: 8)")
    p.add_argument("--timeout", type=float, help="seconds the method may take (default: 300 per 512 x 512 px)")
    p.add_argument("--out", required=True, help="output RGB image (.png), or a folder for a folder of inputs")
    p.set_defaults(handler=_cmd_rectify)

    p = sub.add_parser("mosaic", help="make a (noisy) Bayer mosaic from an RGB image, or a raw DNG from a linear one")
    p.add_argument("rgb", help="RGB image, or a scene-linear OpenEXR (then raw: the camera's colours, --noise, .dng)")
    p.add_argument("--pattern", default="RGGB", help=f"Bayer pattern: {', '.join(PATTERNS)} (default: RGGB)")
    p.add_argument("--sigma", type=float, default=0.0, help="Gaussian noise sigma in 8-bit units (default: 0)")
    p.add_argument("--noise", help=f"raw sensor noise of a linear input: {NOISE_GRAMMAR}")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
    p.add_argument("--image-id", help="noise stream id (default: the file's stem)")
    p.add_argument("--depth", type=int, choices=[8, 16], default=8, help="output bit depth (default: 8)")
    p.add_argument("--out", required=True, help="output mosaic (.png; .dng for a linear input)")
    p.set_defaults(handler=_cmd_mosaic)

    p = sub.add_parser("map", help="write the exact reverse map of a lens onto the pinhole target (.h5 or .mat)")
    p.add_argument("--lens", required=True, help=LENS_GRAMMAR)
    p.add_argument("--size", help="frame WxH in px (default for kb:/ocam: the calibration's own size)")
    p.add_argument("--fov", type=float, help="field of view in degrees of the classical lenses (default 180)")
    p.add_argument("--focal-mm", type=float, help="target pinhole focal length (default: 16)")
    p.add_argument("--fit", type=float, metavar="BALANCE",
                   help="choose the focal length from the lens: 0 = the widest view with every pixel valid, 1 = the "
                        "narrowest that keeps every imaged pixel within 80 deg of the axis (as OpenCV's balance)")
    p.add_argument("--sensor-mm", type=float, default=36.0, help="target sensor width (default: 36)")
    p.add_argument("--allow-large", action="store_true", help=f"allow --size above {MAX_SIZE} px a side")
    p.add_argument("--out", required=True, help="output map (.h5 or .mat)")
    p.set_defaults(handler=_cmd_map)

    p = sub.add_parser("methods", help="list the registered methods")
    p.set_defaults(handler=_cmd_methods)

    if command not in CORE_COMMANDS:
        for ep in entry_points(group="jdr.commands"):
            ep.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The ``jdr`` command: run ``argv``; returns the exit status (2 for bad input, one line)."""
    words = sys.argv[1:] if argv is None else list(argv)
    if words == ["--version"]:  # nothing else to parse: no parser to build
        print(f"jdr {__version__}")
        return 0
    first = next((w for w in words if not w.startswith("-")), None)
    parser = build_parser(first if first in CORE_COMMANDS else None)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version and argument errors
        return int(exc.code or 0)
    try:
        return int(args.handler(args) or 0)
    except BrokenPipeError:  # output piped into head & co.: stop quietly
        sys.stdout = open(os.devnull, "w")
        return 0
    except (JdrInputError, MethodOutputError) as exc:
        print(f"jdr {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written, wherever it was met
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"jdr {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jdr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
