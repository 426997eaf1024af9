"""Paired fisheye / pinhole renders and chessboard renders with Blender (thesis Chapter 4).

Ground-truth settings of ``SPEC.md`` section 2: Cycles on the CPU (or a GPU,
:func:`cycles_device`), box pixel
filter of width 1 (a sensor integrates over its pixel), ``Standard`` view
transform, fixed seeds, 8-bit sRGB PNG, and from the same render the
scene-linear RGB (Rec.709 primaries) as an OpenEXR beside it (float16; float32
where a highlight passes float16's range). The fisheye is Blender's
``FISHEYE_EQUIDISTANT`` panoramic camera (``r = f theta``, image circle inscribed);
the pinhole is a 16 mm lens on a 36 mm sensor with horizontal fit; both use the
same camera object, so they share the pose exactly. ``--lens`` renders the
fisheye through another lens's Blender twin (:mod:`datagen.twin`) on frames of
any ``W x H``.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["RenderSettings", "Renderer", "board_poses", "BOARD_SQUARES", "interruptible", "cycles_device",
           "DEVICES", "FAST_LIGHT_PATHS"]

BOARD_SQUARES = (10, 7)  # squares across and down: 9 x 6 inner corners


@dataclass(frozen=True)
class RenderSettings:
    """How every view of a dataset renders: frame, lens, samples, denoising, device."""

    size: int = 512          # frame width
    fov_deg: float = 180.0
    focal_mm: float = 16.0
    sensor_mm: float = 36.0
    samples: int = 64
    board_samples: int = 8
    denoise: bool = False
    seed: int = 0
    threads: int = 0  # 0: Blender's default (all cores)
    height: int | None = None  # None: square
    board_denoise: bool | None = None  # OIDN on the chessboards; None: as ``denoise``
    lens: dict | None = None   # the rendered lens (jdr.cameras description); None: equidistant of fov_deg
    linear: bool = True        # also write each scene view's scene-linear RGB (OpenEXR)
    device: str = "auto"       # Cycles device: "auto" (a GPU where bpy sees one), "cpu" or "gpu"
    fast: bool = False         # FAST_LIGHT_PATHS and adaptive sampling (other pixels: another dataset)
    board_squares: tuple[int, int] | None = None  # chessboard squares across, down; None: BOARD_SQUARES
    master: dict | None = None  # render the fisheye through an equidistant master (datagen.twin.master_plan)
    lens_random: bool = False  # a lens drawn per view (datagen.lenses.random_lens); each view's map beside it
    textures: tuple[str, ...] = ()  # image files the random scene's materials choose from (--textures)

    @property
    def frame(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.size, self.size if self.height is None else self.height


#: ``--fast``: Cycles settings measured to cut the paper preset's render time by about 30 % on a CPU
#: (benchmark/studies/render_speed.py): light-path limits (Blender's defaults are 12 bounces, 1024 transparent,
#: caustics on), no light tree (these scenes have at most a few lights), and adaptive sampling with a
#: fixed noise threshold (deterministic: the same seed gives the same file, whatever the thread count).
FAST_LIGHT_PATHS = dict(max_bounces=4, diffuse_bounces=2, glossy_bounces=2, transmission_bounces=4,
                        transparent_max_bounces=8, volume_bounces=0, caustics_reflective=False,
                        caustics_refractive=False, use_light_tree=False, use_adaptive_sampling=True,
                        adaptive_threshold=0.02, adaptive_min_samples=8)

#: What ``--device`` accepts.
DEVICES = ("auto", "cpu", "gpu")
#: Cycles's GPU back-ends, in the order ``auto`` and ``gpu`` try them.
_GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")


def cycles_device(request: str = "auto") -> tuple[str, str]:
    """Choose Cycles's device: ``(scene.cycles.device, description)``, e.g. ``("GPU", "OPTIX: NVIDIA H100")``.

    ``auto`` takes the first back-end of OptiX, CUDA, HIP, oneAPI and Metal for
    which bpy sees a GPU and enables its GPUs; otherwise the CPU. ``gpu`` insists
    on a GPU, ``cpu`` never looks. GPU and CPU renders differ in noise, not in
    geometry, so the manifest records the device of every view.

    Raises
    ------
    JdrInputError
        ``request`` is not one of :data:`DEVICES`, or ``gpu`` where there is none.
    """
    from jdr.errors import JdrInputError

    if request not in DEVICES:
        raise JdrInputError(f"--device must be {', '.join(DEVICES)}; got '{request}'")
    if request == "cpu":
        return "CPU", "CPU"
    import bpy

    preferences = bpy.context.preferences.addons["cycles"].preferences
    # Cycles warns (CUEW, HIPEW ...) about every GPU library it cannot open: noise on a CPU machine, but
    # the diagnosis when a GPU was asked for and is not found, so --device gpu keeps it for its error
    with tempfile.TemporaryFile("w+") as said:
        with _quiet(1, said), _quiet(2, said):
            preferences.refresh_devices()
        said.seek(0)
        probe = "; ".join(line.split("|", 1)[-1].strip().removeprefix("WARNING ")
                          for line in said.read().splitlines() if line.strip())
    for backend in _GPU_BACKENDS:
        try:
            gpus = [d for d in preferences.get_devices_for_type(backend) if d.type != "CPU"]
        except (TypeError, ValueError):  # a back-end this build of Blender does not know
            continue
        if gpus:
            preferences.compute_device_type = backend
            for device in preferences.devices:
                device.use = device.type == backend
            return "GPU", f"{backend}: {', '.join(sorted({d.name for d in gpus}))}"
    if request == "gpu":
        raise JdrInputError(f"--device gpu: Cycles sees no GPU on {os.uname().nodename} (looked for "
                            f"{', '.join(_GPU_BACKENDS)}" + (f"; Cycles said: {probe}" if probe else "")
                            + "); use --device cpu or auto")
    return "CPU", "CPU"


@contextlib.contextmanager
def _quiet(stream: int = 1, into=None):
    """Silence Blender's per-tile prints on the C-level stdout (or ``stream``) during a render.

    With ``into``, send them to that open file instead.
    """
    try:
        (sys.stdout if stream == 1 else sys.stderr).flush()  # Python's buffered text goes out first
        fd = os.dup(stream)
    except (OSError, ValueError):  # no real stdout (e.g. captured by a test runner)
        yield
        return
    with contextlib.ExitStack() as files:
        null = into if into is not None else files.enter_context(open(os.devnull, "w"))
        os.dup2(null.fileno(), stream)
        try:
            yield
        finally:
            os.dup2(fd, stream)
            os.close(fd)


@contextlib.contextmanager
def interruptible(command: str, kept):
    """Make Ctrl-C and SIGTERM end the process at once, even inside a Blender render.

    Blender renders in native code: Python's KeyboardInterrupt would only be
    raised when the render returns (minutes, for a large image). Python's C-level
    handler still writes the signal number to a wakeup file descriptor, and
    Blender releases the GIL while it renders, so a helper thread reading that
    descriptor prints one line and ends the process (exit status 128 + signal).
    Images and manifests are written to temporary names and renamed, so what is
    finished stays finished. ``kept()`` says what is kept, in the last line.
    """
    import signal
    import sys
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, lambda *_: None)  # a Python-level handler, so the C-level one writes the wakeup fd
    old_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def watch():
        data = os.read(read_fd, 1)
        if data:
            number = data[0]
            name = "interrupted" if number == signal.SIGINT else f"stopped by signal {number}"
            sys.stderr.write(f"\n{command}: {name}; {kept()}\n")
            sys.stderr.flush()
            _remove_session_files()
            os._exit(128 + number)

    watcher = threading.Thread(target=watch, name="jdr-interrupt", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(old_fd)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        os.close(write_fd)  # ends the watcher (read returns b"")
        watcher.join(1)
        os.close(read_fd)


def _remove_session_files() -> None:
    """Remove this process's temporary folders: the scenes' texture files and Blender's session folder.

    Called before an interrupted render ends the process with ``os._exit``, which runs no
    ``atexit`` handler (so neither the textures' nor bpy's own clean-up).
    """
    import shutil
    import sys

    kit = sys.modules.get("blender_scenes._kit")
    folders = [getattr(kit, "_IMAGE_DIR", None)]
    bpy = sys.modules.get("bpy")
    if bpy is not None:
        folders.append(getattr(bpy.app, "tempdir", None))
    for folder in filter(None, folders):
        shutil.rmtree(folder, ignore_errors=True)


class Renderer:
    """Owns the Blender scene state: render settings and the shared camera."""

    def __init__(self, settings: RenderSettings):
        import bpy

        self.bpy = bpy
        self.settings = settings
        self.device_type, self.device = cycles_device(settings.device)
        self._master = None  # the master plan while the fisheye renders through one
        self._lens = None  # the lens the fisheye renders through (a description)

    def configure(self) -> None:
        """Apply the ground-truth settings to the current scene and add the camera."""
        bpy, s = self.bpy, self.settings
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = self.device_type
        scene.cycles.samples = s.samples
        scene.cycles.use_adaptive_sampling = False
        for name, value in (FAST_LIGHT_PATHS if s.fast else {}).items():
            setattr(scene.cycles, name, value)
        scene.cycles.pixel_filter_type = "BOX"
        scene.cycles.filter_width = 1.0
        scene.cycles.seed = s.seed  # denoising is set per view, in render()
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.render.resolution_x, scene.render.resolution_y = s.frame
        scene.render.resolution_percentage = 100
        scene.render.film_transparent = False
        scene.render.image_settings.file_format = "PNG"
        scene.render.image_settings.color_mode = "RGB"
        scene.render.image_settings.color_depth = "8"
        scene.render.image_settings.compression = 15
        # No metadata (date, render time, host ...) in the PNGs: identical renders give identical files.
        for name in dir(scene.render):
            if name.startswith("use_stamp"):
                setattr(scene.render, name, False)
        if s.threads:
            scene.render.threads_mode = "FIXED"
            scene.render.threads = s.threads
        data = bpy.data.cameras.new("jdr_camera")
        data.clip_start = 0.01
        data.clip_end = 500.0
        self.camera = bpy.data.objects.new("jdr_camera", data)
        scene.collection.objects.link(self.camera)
        scene.camera = self.camera

    def set_fisheye(self, lens: dict | None = None, *, master: dict | None = None) -> None:
        """The fisheye through ``lens`` (a rendered lens's description; default the settings' lens).

        ``master`` is its master plan where no Blender camera renders it (:func:`datagen.twin.twin_for`);
        :func:`datagen.twin.blender_camera` gives the camera.
        """
        from .twin import blender_camera

        data = self.camera.data
        scene = self.bpy.context.scene
        if lens is None:
            lens, master = self.settings.lens, self.settings.master
        if master:  # the lens is no Blender camera: a square equidistant master, resampled in render()
            camera = blender_camera(None, fov_deg=float(master["fov_deg"]))
            scene.render.resolution_x = scene.render.resolution_y = int(master["size"])
        else:
            camera = blender_camera(lens, fov_deg=self.settings.fov_deg, sensor_mm=self.settings.sensor_mm)
            scene.render.resolution_x, scene.render.resolution_y = self.settings.frame
        self._master, self._lens = master, lens
        data.type = camera.pop("type")
        data.panorama_type = camera.pop("panorama_type")
        for name, value in camera.items():
            setattr(data, name, value)

    def set_pinhole(self) -> None:
        """Make the camera the pinhole partner: ``focal_mm`` on a ``sensor_mm`` sensor, horizontal fit."""
        scene = self.bpy.context.scene
        scene.render.resolution_x, scene.render.resolution_y = self.settings.frame
        self._master = None
        data = self.camera.data
        data.type = "PERSP"
        data.lens = self.settings.focal_mm
        data.sensor_fit = "HORIZONTAL"
        data.sensor_width = self.settings.sensor_mm

    def set_depth_of_field(self, focus_distance: float | None, fstop: float | None) -> None:
        """Focus at ``focus_distance`` m with aperture ``fstop`` (None: no depth of field)."""
        dof = self.camera.data.dof
        dof.use_dof = focus_distance is not None
        if focus_distance is not None:
            dof.focus_distance = focus_distance
            dof.aperture_fstop = fstop or 8.0

    def render(self, path: Path, samples: int | None = None, seed: int | None = None,
               denoise: bool | None = None, linear_path: Path | None = None) -> float:
        """Render the current view to ``path`` (temporary name, then rename); return seconds.

        With ``linear_path``, the same render's scene-linear RGB is also written
        there (:func:`jdr.files.write_linear`: OpenEXR without metadata),
        before the PNG, so a PNG on disk always has its linear file when asked.
        """
        scene = self.bpy.context.scene
        scene.cycles.samples = samples or self.settings.samples
        if self._master:  # as many rays per target pixel as a direct render
            scene.cycles.samples = max(1, math.ceil(scene.cycles.samples * float(self._master["sample_scale"])))
        denoise = self.settings.denoise if denoise is None else denoise
        scene.cycles.use_denoising = bool(denoise)
        if denoise:
            scene.cycles.denoiser = "OPENIMAGEDENOISE"
        scene.cycles.seed = self.settings.seed if seed is None else seed
        from jdr.files import check_free_space

        check_free_space(path, self._view_bytes(linear_path is not None))  # before any folder or file is made
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.tmp.png")
        final = path.with_name(f".{path.stem}.tmp2.png")
        scene.render.filepath = str(tmp)
        start = time.perf_counter()
        try:
            with _quiet():
                self.bpy.ops.render.render(write_still=True)
            seconds = time.perf_counter() - start
            self._write_png(tmp, final, path)
            if linear_path is not None:
                self._save_linear(linear_path)
            os.replace(final, path)
        finally:  # a failure (a disk that filled up) leaves no temporary file
            tmp.unlink(missing_ok=True)
            final.unlink(missing_ok=True)
        return seconds

    def _view_bytes(self, linear: bool) -> int:
        """About what rendering one view writes: Blender's files (the master's, if any) and ours."""
        width, height = self.settings.frame
        side = int(self._master["size"]) if self._master else 0
        rendered = side * side if side else width * height
        return rendered * (3 + (12 if linear else 0)) + width * height * (3 + (6 if linear else 0))

    def _write_png(self, tmp: Path, final: Path, path: Path) -> None:
        """Blender's PNG re-encoded (through the master, if any) to ``final``.

        Without Blender's and Cycles' metadata chunks (render times, dates), so that identical
        renders give byte-identical files and the manifest's sha256 is reproducible.
        """
        import cv2

        from jdr.files import check_free_space

        pixels = cv2.imread(str(tmp), cv2.IMREAD_UNCHANGED)
        if pixels is not None and self._master:
            pixels = np.clip(np.round(self._resample(pixels.astype(np.float32))), 0, 255).astype(np.uint8)
        if pixels is None or not cv2.imwrite(str(final), pixels, [cv2.IMWRITE_PNG_COMPRESSION, 6]):
            check_free_space(path, self._view_bytes(False))  # a disk that filled up is said so, in one line
            raise RuntimeError(f"{path}: Blender wrote no readable image")

    def _save_linear(self, path: Path) -> None:
        """The last render's Combined pass as scene-linear RGB: Blender writes float EXR without a view transform.

        It is read back and rewritten without Blender's metadata.
        """
        from jdr.files import read_linear, write_linear

        scene = self.bpy.context.scene
        settings = scene.render.image_settings
        tmp = path.with_name(f".{path.stem}.blender.exr")
        previous = {name: getattr(settings, name) for name in ("file_format", "color_mode", "color_depth")}
        settings.file_format = "OPEN_EXR"
        settings.color_depth = "32"
        settings.exr_codec = "ZIP"
        try:
            self.bpy.data.images["Render Result"].save_render(str(tmp), scene=scene)
        finally:
            for name, value in previous.items():  # the PNG settings of configure()
                setattr(settings, name, value)
        try:
            linear = read_linear(tmp)
            write_linear(path, self._resample(linear) if self._master else linear)
        finally:
            tmp.unlink(missing_ok=True)

    def _resample(self, master: np.ndarray) -> np.ndarray:
        """A master view resampled through the settings' lens (:func:`datagen.twin.resample_master`)."""
        from jdr.cameras import lens_from_dict

        from .twin import resample_master

        plan = self._master
        return resample_master(master, lens_from_dict(self._lens), float(plan["fov_deg"]),
                               subsamples=int(plan["subsamples"]))

    # ----------------------------------------------------------------------------------------
    # chessboards
    # ----------------------------------------------------------------------------------------

    def build_chessboard(self, square: float) -> None:
        """An empty scene with a 10 x 7 chessboard of emission squares and the camera at the origin.

        The squares are exact black and white, with a white border; the camera looks down -Z.
        """
        import bmesh

        from blender_scenes import _kit

        bpy = self.bpy
        _kit.reset()
        self.configure()
        _kit.world((0.5, 0.5, 0.5), 1.0)
        white = _kit.emission("white", (1, 1, 1), 0.9)
        black = _kit.emission("black", (0, 0, 0), 1.0)
        nx, ny = self.settings.board_squares or BOARD_SQUARES
        mesh = bpy.data.meshes.new("board")
        bm = bmesh.new()
        margin = 1
        for j in range(-margin, ny + margin):
            for i in range(-margin, nx + margin):
                x0, y0 = (i - nx / 2) * square, (j - ny / 2) * square
                verts = [bm.verts.new((x0 + dx * square, y0 + dy * square, 0.0)) for dx, dy in
                         ((0, 0), (1, 0), (1, 1), (0, 1))]
                face = bm.faces.new(verts)
                inside = 0 <= i < nx and 0 <= j < ny
                face.material_index = 1 if inside and (i + j) % 2 == 0 else 0
        bm.to_mesh(mesh)
        bm.free()
        mesh.materials.append(white)
        mesh.materials.append(black)
        self.board = bpy.data.objects.new("board", mesh)
        bpy.context.scene.collection.objects.link(self.board)
        self.camera.location = (0, 0, 0)
        self.camera.rotation_euler = (0, 0, 0)
        self.set_fisheye()

    def place_board(self, rotation_cv: np.ndarray, translation_cv: np.ndarray) -> None:
        """Put the board at an OpenCV-frame pose (x right, y down, z forward from the camera)."""
        from mathutils import Matrix

        # Blender camera frame: x right, y up, z backwards.
        flip = np.diag([1.0, -1.0, -1.0])
        rotation = flip @ rotation_cv
        translation = flip @ translation_cv
        m = np.eye(4)
        m[:3, :3] = rotation
        m[:3, 3] = translation
        self.board.matrix_world = Matrix(m.tolist())


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def board_poses(rng: np.random.Generator, count: int, fov_deg: float, square: float,
                max_tilt_deg: float = 45.0, *, lens=None, squares: tuple[int, int] | None = None
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Seeded board poses (OpenCV frame) covering the field of view from the centre outwards.

    Each board spans 45-75 deg of view; its centre's off-axis angle is stratified
    over ``[0, min(fov / 2, 90) - span / 2 - 4]`` degrees, so boards reach from the
    centre to corners 85 deg off-axis (OpenCV's pose initialisation needs the board
    in front of the camera); azimuths are uniform; each board faces the camera,
    tilted up to ``max_tilt_deg`` about a random in-plane axis. With a ``lens``
    (a :class:`jdr.cameras.Lens`), ``fov / 2`` becomes, along each board's azimuth,
    the lens's field of view or the frame's edge, whichever is nearer (a 4:3
    frame cuts the image circle); the square equidistant lens gives the same poses.
    """
    from .twin import max_off_axis

    nx, ny = squares or BOARD_SQUARES
    width = nx * square
    poses = []
    for k in range(count):
        span_deg = rng.uniform(45, 75)
        stratum = (k + rng.random()) / count
        phi = rng.uniform(0, 2 * math.pi)
        limit_deg = math.degrees(max_off_axis(lens, fov_deg, phi))
        max_off = max(0.0, min(limit_deg, 90.0) - span_deg / 2.0 - 4.0)
        off = math.radians(max_off * math.sqrt(stratum))
        direction = np.array([math.sin(off) * math.cos(phi), math.sin(off) * math.sin(phi), math.cos(off)])
        span = math.radians(span_deg)
        distance = width / (2 * math.tan(span / 2))
        # Board frame: z axis (normal) points away from the camera, x along the rows.
        z_axis = direction
        helper = np.array([0.0, 1.0, 0.0]) if abs(direction[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x_axis = np.cross(helper, z_axis)
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(z_axis, x_axis)
        facing = np.stack([x_axis, y_axis, z_axis], axis=1)
        tilt_axis = rng.normal(size=2)
        tilt = _rotation(facing @ np.array([tilt_axis[0], tilt_axis[1], 0.0]),
                         math.radians(rng.uniform(-max_tilt_deg, max_tilt_deg)))
        spin = _rotation(z_axis, rng.uniform(0, 2 * math.pi))
        rotation = tilt @ spin @ facing
        poses.append((rotation, distance * direction))
    return poses
