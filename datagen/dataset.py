"""The dataset generator: presets, the plan of views, the manifest, resumable, sharded and Dask runs.

Layout written (the York layout, so :class:`jdr.datasets.PairedDataset` reads it)::

    DIR/<scene>/fisheye/NNNN.png        DIR/<scene>/perspective/NNNN.png
    DIR/<scene>/fisheye/NNNN.exr        DIR/<scene>/perspective/NNNN.exr  (scene-linear, same render)
    DIR/chessboards/NNNN.png            DIR/calibration.h5  (jdr calibrate)
    DIR/manifest.json                   (or DIR/manifests/shard-K-of-N.json per shard)

``manifest.json`` holds the settings, the seed, bpy and jdr versions, the
environments that rendered it (:func:`jdr.environment.capture` with bpy, by id),
and one entry per file: sha256, render seconds, environment id, scene, frame,
camera and pose (for chessboards the true board pose, OpenCV frame), and for scene views
``linear``: the scene-linear OpenEXR's path and sha256. A view counts as done only when
its files exist and match their recorded sha256 (a dataset rendered before linear files
existed gains them on a re-run: the view is rendered again, the EXR written, the PNG
left as it is, and ``same_render`` records whether the new render's PNG is byte-identical
to the kept one); images are written to a
temporary name and renamed, and the manifest is rewritten (atomically) after
every view, so an interrupted run loses at most the view in flight.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from jdr import maps
from jdr.files import check_output_dir, removed_if_left_empty, sha256_file
from jdr.errors import JdrInputError

from .card import write_card
from .render import BOARD_SQUARES, DEVICES, RenderSettings

__all__ = ["PRESETS", "Preset", "View", "plan", "load_manifest", "render_dataset", "parse_shard", "FORMAT",
           "MAX_SIZE"]

FORMAT = "jdr-dataset/1"


@dataclass(frozen=True)
class Preset:
    scenes: tuple[str, ...]
    frames: int | dict  # poses per scene: one number, or {scene: poses}
    boards: int
    render: RenderSettings
    lens: str | None = None  # a jdr.cameras.parse_lens spec; None: Blender's equidistant fisheye


# Samples: with OIDN denoising, two renders of one view with different seeds differ by
# 45-51 dB PSNR (default, 256 px, 64 spp) and 46-52 dB (paper, 512 px, 32 spp), far below
# the sigma = 5 noise (34 dB); benchmark/studies/render_noise.py measures it.
#: A new Blender camera's focal length (mm).
BLENDER_DEFAULT_LENS_MM = 50.0
#: The largest ``--size`` rendered without ``--allow-large`` (:data:`jdr.maps.MAX_SIZE`).
MAX_SIZE = maps.MAX_SIZE

# Chessboards: 64 samples without OIDN (jdr 0.2). The denoiser shifts corners by ~0.01 px and 8
# samples quantise each edge's pixel coverage; with linear-light corners (jdr calibrate's default
# for renders) the calibrated map comes within 0.012-0.021 px of the exact one on five unseen
# 150-board sets at 512 px (results/calibration_linear_corners_spp64.csv), and a board renders
# faster than 8 samples with OIDN (2-3.4 s against 4.5 s at 512 px).
PRESETS = {
    # CI: seconds. Two scenes, one pose each, a dozen boards.
    "tiny": Preset(("box", "teddy"), 1, 12, RenderSettings(size=256, samples=4, board_samples=4)),
    # make demo: a few minutes on 2 cores.
    "default": Preset(("box", "chair", "skull", "teddy", "gallery"), 2, 40,
                      RenderSettings(size=256, samples=64, board_samples=64, denoise=True,
                                     board_denoise=False)),
    # Like the thesis: 4+ scenes, 140 pairs, 150 boards, 512 px.
    "paper": Preset(("box", "chair", "skull", "teddy", "room", "street", "gallery"), 20, 150,
                    RenderSettings(size=512, samples=32, board_samples=64, denoise=True,
                                   board_denoise=False)),
    # Like the thesis's Multi-FoV experiment (Table 5.1): room and an urban canyon, 5 and 25 poses,
    # a 4:3 frame and a lens that is not equidistant (equisolid, 180 deg, exact in Blender).
    "multifov": Preset(("room", "city"), {"room": 5, "city": 25}, 60,
                       RenderSettings(size=640, height=480, samples=32, board_samples=64, denoise=True,
                                      board_denoise=False),
                       lens="equisolid"),
}


@dataclass(frozen=True)
class View:
    """One image to render."""

    index: int
    kind: str          # "fisheye", "perspective" or "chessboard"
    scene: str         # scene name, or "chessboards"
    frame: int

    @property
    def relpath(self) -> str:
        folder = "chessboards" if self.kind == "chessboard" else f"{self.scene}/{self.kind}"
        return f"{folder}/{self.frame:04d}.png"


def _frames_of(frames, scene: str) -> int:
    return int(frames[scene]) if isinstance(frames, dict) else int(frames)


def plan(scenes, frames, boards: int) -> list[View]:
    """Every view of the dataset in a fixed order (the basis of sharding); ``frames`` per scene or for all."""
    views = []
    for scene in scenes:
        for frame in range(1, _frames_of(frames, scene) + 1):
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




def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _manifest_paths(root: Path) -> list[Path]:
    paths = [root / "manifest.json"] if (root / "manifest.json").is_file() else []
    if (root / "manifests").is_dir():
        paths += sorted((root / "manifests").glob("shard-*.json"))
    return paths


def load_manifest(root: str | os.PathLike) -> dict | None:
    """The dataset's manifest, merged over ``manifest.json`` and every shard manifest; None if none."""
    root = Path(root)
    merged = None
    for path in _manifest_paths(root):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise JdrInputError(f"{path}: unreadable manifest ({exc.__class__.__name__})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise JdrInputError(f"{path}: not a jdr dataset manifest (no \"format\": \"{FORMAT}\" object)")
        for name, kind in (("identity", dict), ("settings", dict), ("files", dict)):
            if not isinstance(data.get(name), kind):
                raise JdrInputError(f"{path}: damaged jdr dataset manifest ('{name}' is missing or not an object)")
        if merged is None:
            merged = dict(data, files=dict(data.get("files", {})))
        else:
            if data.get("identity") != merged.get("identity"):
                raise JdrInputError(f"{path}: shard manifest of a different dataset")
            merged["files"].update(data.get("files", {}))
            merged.setdefault("environments", {}).update(data.get("environments", {}))
    return merged


def _identity(settings: dict) -> dict:
    """The settings that define the dataset: what must match for a re-run to continue it.

    The frame height and the lens join only when they differ from the square
    equidistant default, so datasets rendered before lenses had names keep their identity.
    """
    keys = ("scenes", "frames", "boards", "size", "fov_deg", "focal_mm", "sensor_mm", "samples", "board_samples",
            "denoise", "seed", "square_m")
    identity = {k: settings[k] for k in keys}
    for key in ("height", "lens", "master"):
        if settings.get(key) is not None:
            identity[key] = settings[key]
    # OIDN on the boards joins only when it differs from the scenes' (None meant "as the scenes")
    if settings.get("board_denoise") is not None and bool(settings["board_denoise"]) != bool(settings["denoise"]):
        identity["board_denoise"] = bool(settings["board_denoise"])
    if settings.get("fast"):
        identity["fast"] = True
    if list(settings.get("board_squares") or BOARD_SQUARES) != list(BOARD_SQUARES):
        identity["board_squares"] = list(settings["board_squares"])
    return identity


def resolve_lens(spec: str | None, frame: tuple[int, int], fov_deg: float | None, sensor_mm: float, *,
                 default_fov: float = 180.0, focal_mm: float = 16.0, twin: str = "auto"):
    """The rendered lens for ``--lens SPEC`` on ``frame``: (lens or None, twin report or None).

    None stands for the square equidistant default (Blender's own
    FISHEYE_EQUIDISTANT, today's datasets byte for byte). ``fov_deg`` is the
    user's ``--fov`` (None if not given), ``default_fov`` the preset's;
    ``twin="resampled"`` renders through a master view even where a Blender
    camera is exact (:func:`datagen.twin.twin_for`).
    """
    from jdr.cameras import Equidistant, parse_lens

    from .twin import twin_for

    width, height = frame
    if spec is None:
        if width == height:
            return None, None
        spec = "equidistant"
    if fov_deg is None and spec.split(":")[0].lower() not in ("kb", "ocam"):
        fov_deg = default_fov
    lens = parse_lens(spec, frame, fov_deg=fov_deg, sensor_mm=sensor_mm)
    if (twin == "auto" and isinstance(lens, Equidistant) and width == height
            and lens.centre == ((width - 1) / 2, (height - 1) / 2)):
        return None, None
    rendered, report = twin_for(lens, sensor_mm=sensor_mm, focal_mm=focal_mm, resampled=twin == "resampled")
    report["spec"] = spec
    return rendered, report


def _versions() -> dict:
    import bpy

    import jdr

    return {"bpy": bpy.app.version_string, "jdr": jdr.__version__}


def render_dataset(out: str | os.PathLike, *, preset: str = "default", scenes=None, frames=None, boards=None,
                   size=None, fov_deg=None, samples=None, board_samples=None, seed=None, shard: str | None = None,
                   progress: bool = True, allow_large: bool = False, lens: str | None = None,
                   board_denoise: bool | None = None, linear: bool = True, device: str = "auto",
                   dask: str | None = None, threads: int = 0, fast: bool = False,
                   board: tuple[int, int] | None = None, twin: str = "auto") -> dict:
    """Render (or complete) a dataset in ``out``; returns the manifest of this run's shard.

    ``size`` is the frame width (a square frame) or ``(W, H)`` / ``"WxH"``
    (for a ``kb:``/``ocam:`` lens, by default the calibration's own frame);
    ``twin`` ``"auto"`` (a Blender camera where one renders the lens exactly,
    else an equidistant master resampled through it) or ``"resampled"``
    (always the master, e.g. to measure its cost); ``board`` the chessboard's inner corners ``(cols, rows)`` (default 9 x 6; an
    odd x odd board has no orientation mark, like many printed ones);
    ``lens`` a lens of the :func:`jdr.cameras.parse_lens` grammar, rendered
    through its Blender twin (:mod:`datagen.twin`; the manifest records the lens
    asked for, the lens rendered and the fit's residual). ``linear`` writes each
    scene view's scene-linear RGB as OpenEXR beside its PNG (for ``jdr bench
    --protocol raw``); on a dataset without them, a re-run adds them. ``device``
    is Cycles's (:func:`datagen.render.cycles_device`; each view's entry records
    the one used); ``threads`` its CPU threads (0: all cores); ``fast`` the
    :data:`datagen.render.FAST_LIGHT_PATHS` (another dataset). ``dask``
    (``ADDRESS`` or ``local:N``, :mod:`jdr.cluster`) renders every view as a task
    on a Dask cluster; this process alone writes the manifest, and the files are
    those of a serial run, byte for byte.

    ``--size`` above :data:`MAX_SIZE` needs ``allow_large``. Ctrl-C (or SIGTERM)
    stops the run at once, even in the middle of a Blender render (see
    :func:`datagen.render.interruptible`): the views finished so far and the
    manifest are kept, and a re-run completes the rest.

    Raises
    ------
    JdrInputError
        Unknown preset or scene, invalid FOV, size or samples, a bad shard, or an
        output folder holding a different dataset.
    """
    if preset not in PRESETS:
        raise JdrInputError(f"unknown preset '{preset}' (known: {', '.join(PRESETS)})")
    from blender_scenes import SCENES

    base = PRESETS[preset]
    lens = base.lens if lens is None else lens
    if size is None and lens is not None and lens.split(":")[0].lower() in ("kb", "ocam"):
        from jdr.cameras import parse_lens

        calibrated = parse_lens(lens)  # a calibration file renders at its own frame unless --size says otherwise
        size = f"{calibrated.width}x{calibrated.height}"
    height = None
    if isinstance(size, str) and size.strip().isdigit():
        size = int(size)
    if size is not None and not isinstance(size, int):
        from jdr.cameras import parse_size

        size, height = parse_size(size, even=False)
        height = None if height == size else height
    scenes = tuple(base.scenes if scenes is None else scenes)
    unknown = [s for s in scenes if s not in SCENES]
    if unknown or not scenes:
        raise JdrInputError(f"unknown scene {', '.join(unknown) or '(none)'} (known: {', '.join(SCENES)})")
    settings = replace(base.render, **{k: v for k, v in dict(size=size, fov_deg=fov_deg, samples=samples,
                                                             board_samples=board_samples, seed=seed,
                                                             board_denoise=board_denoise).items() if v is not None},
                       linear=bool(linear), device=device, threads=int(threads),
                       fast=bool(fast) or base.render.fast)
    if board is not None:
        cols, rows = (int(n) for n in board)
        if cols < 3 or rows < 3:
            raise JdrInputError(f"--board needs at least 3 x 3 inner corners, got {cols} x {rows}")
        if (cols + 1, rows + 1) != BOARD_SQUARES:
            settings = replace(settings, board_squares=(cols + 1, rows + 1))
    if frames is None:
        frames = dict(base.frames) if isinstance(base.frames, dict) else base.frames
        if isinstance(frames, dict):
            missing = [s for s in scenes if s not in frames]
            if missing:
                raise JdrInputError(f"preset '{preset}' has no pose count for {', '.join(missing)}; give --frames")
            frames = {s: frames[s] for s in scenes}
    else:
        frames = int(frames)
    boards = base.boards if boards is None else int(boards)
    if not 0 < settings.fov_deg <= 360:
        raise JdrInputError(f"--fov must be in (0, 360] degrees, got {settings.fov_deg:g}")
    if size is not None:  # --size sets the whole frame: one number is a square, whatever the preset's height
        settings = replace(settings, height=height)
    width, height = settings.frame
    if min(width, height) < 16 or width % 2 or height % 2:
        raise JdrInputError(f"--size must be an even number >= 16 (each way, for WxH), got "
                            f"{width if width == height else f'{width} x {height}'}")
    if max(width, height) > MAX_SIZE and not allow_large:
        raise JdrInputError(f"--size {width} x {height} is above the limit of {MAX_SIZE} px; add --allow-large to "
                            "render it anyway")
    if settings.samples < 1 or settings.board_samples < 1:
        raise JdrInputError(f"--samples and --board-samples must be >= 1, got {settings.samples} and "
                            f"{settings.board_samples}")
    if min(_frames_of(frames, s) for s in scenes) < 1 or boards < 0:
        raise JdrInputError(f"--frames must be >= 1 and boards >= 0, got {frames} and {boards}")
    if twin not in ("auto", "resampled"):
        raise JdrInputError(f"--twin must be auto or resampled, got '{twin}'")
    if twin == "resampled" and lens is None:
        lens = "equidistant"
    rendered_lens, twin_report = resolve_lens(lens, (width, height), fov_deg, settings.sensor_mm,
                                              default_fov=base.render.fov_deg, focal_mm=settings.focal_mm, twin=twin)
    if rendered_lens is not None:
        settings = replace(settings, lens=rendered_lens.to_dict(),
                           fov_deg=float(np.degrees(2 * rendered_lens.max_theta)), master=twin_report.get("master"))
    k, n = parse_shard(shard)
    if settings.threads < 0:
        raise JdrInputError(f"--threads must be >= 0 (0: all cores), got {settings.threads}")
    if settings.device not in DEVICES:
        raise JdrInputError(f"--device must be {', '.join(DEVICES)}; got '{settings.device}'")
    if dask is not None:
        from jdr.cluster import parse_dask

        parse_dask(dask)
        if n > 1:
            raise JdrInputError("--dask and --shard split the work two ways; give one of them")
    from .render import interruptible

    try:
        # Ctrl-C inside bpy's native start-up raised KeyboardInterrupt half-way and crashed or hung Blender
        with interruptible("jdr render", lambda: "nothing was rendered"):
            import bpy  # noqa: F401
    except ImportError:
        raise JdrInputError("bpy is not installed: pip install bpy==5.3.0 (Python 3.13)") from None

    root = check_output_dir(out)
    square = 0.03
    description = dict(asdict(settings), preset=preset, scenes=list(scenes), frames=frames, boards=boards,
                       square_m=square, board_squares=list(settings.board_squares or BOARD_SQUARES))
    if twin_report is not None:
        description["lens_twin"] = twin_report
    identity = _identity(description)
    existing = load_manifest(root) if root.exists() else None
    if existing is not None and existing.get("identity") != identity:
        raise JdrInputError(f"{root}: holds a different dataset (its manifest's settings differ); "
                            "choose another --out")
    with removed_if_left_empty(root):  # a refusal after this (no GPU, no scheduler) leaves no empty --out
        root.mkdir(parents=True, exist_ok=True)
        manifest_path = root / "manifest.json" if n == 1 else root / "manifests" / f"shard-{k}-of-{n}.json"
        manifest_path.parent.mkdir(parents=True, exist_ok=True)
        own = json.loads(manifest_path.read_text()) if manifest_path.is_file() else None
        if own is None:
            own = dict(format=FORMAT, identity=identity, settings=description, versions=_versions(),
                       shard=[k, n], files={})
        done = dict(existing["files"]) if existing else {}
        from jdr.environment import PACKAGES, RENDER_PACKAGES, capture, environment_id

        environment = capture(PACKAGES + RENDER_PACKAGES)
        env_id = environment_id(environment)
        own.setdefault("environments", {})[env_id] = environment

        views = [v for v in plan(scenes, frames, boards) if v.index % n == k - 1]
        intact = {v.relpath for v in views if _intact(root, v.relpath, done.get(v.relpath))}
        needs_linear = {v.relpath for v in views if settings.linear and v.kind != "chessboard"
                        and not _linear_intact(root, done.get(v.relpath))}
        todo = [v for v in views if v.relpath not in intact or v.relpath in needs_linear]
        # views whose PNG is kept and only the linear file is made (a dataset from before linear files)
        keep = {rel: done[rel] for rel in intact & needs_linear}
        from tqdm import tqdm

        from .render import Renderer, board_poses

        rng_boards = np.random.default_rng([settings.seed, 1])
        all_board_poses = board_poses(rng_boards, boards, settings.fov_deg, square, lens=rendered_lens,
                                      squares=settings.board_squares) if boards else []
        bar = tqdm(todo if dask is None else None, total=len(todo), unit="view", disable=not progress,
                   desc=f"render {root.name}" + (f" [{k}/{n}]" if n > 1 else "")
                   + (f" [dask {dask}]" if dask else ""))

        def kept_line() -> str:
            return (f"the {len(own['files'])} finished views in {manifest_path.name} are kept; re-run to complete "
                    "the dataset")

        if dask is None:
            with interruptible("jdr render", kept_line):
                renderer = Renderer(settings)  # the scene build and Cycles' device probe are native code too
                _render_views(bar, root, renderer, settings, all_board_poses, frames, own, manifest_path, square,
                              env_id, keep)
        elif todo:
            _render_views_dask(dask, todo, bar, root, settings, all_board_poses, frames, own, manifest_path,
                               square, keep, kept_line)
        bar.close()
        if n == 1:  # a shard's folder is described when the shards are merged
            write_card(root, own)
        return own


def _render_views(bar, root, renderer, settings, all_board_poses, frames, own, manifest_path, square,
                  env_id, keep) -> None:
    state = {"renderer": renderer}
    for view in bar:
        bar.set_postfix_str(view.relpath)
        entry = _render_one(state, root, settings, view, scene_frames=_scene_frames(frames, view),
                            board_pose=all_board_poses[view.frame - 1] if view.kind == "chessboard" else None,
                            square=square, env_id=env_id, kept=keep.get(view.relpath))
        _record(own, manifest_path, view, entry)


def _render_views_dask(dask, todo, bar, root, settings, all_board_poses, frames, own, manifest_path, square, keep,
                       kept_line) -> None:
    """Every view a task on the cluster (:func:`_dask_view`), in plan order, so that a worker meets the views
    of one scene one after another and builds each scene once; the manifest is written here as views finish."""
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    from jdr.cluster import connect

    with connect(dask, root=root, write=True, needs=("bpy",)) as workers:
        client = workers.client
        futures = {}
        for view in todo:
            job = dict(settings=asdict(settings), root=str(root), view=asdict(view),
                       scene_frames=_scene_frames(frames, view), square=square,
                       board_pose=[np.asarray(a).tolist() for a in all_board_poses[view.frame - 1]]
                       if view.kind == "chessboard" else None, kept=keep.get(view.relpath))
            future = client.submit(_dask_view, job, workers.task_context(), pure=False,
                                   key=f"jdr-render-{view.index:06d}-{uuid.uuid4().hex[:8]}")
            futures[future] = view
        try:
            for future in as_completed(futures):
                view = futures[future]
                try:
                    entry, env_id, environment = future.result()
                except KilledWorker:
                    raise RuntimeError(f"{root / view.relpath}: the view killed the Dask worker rendering it, "
                                       "on every worker tried") from None
                own.setdefault("environments", {})[env_id] = environment
                _record(own, manifest_path, view, entry)
                bar.set_postfix_str(view.relpath, refresh=False)
                bar.update()
        except (KeyboardInterrupt, FutureCancelledError):
            print(f"\njdr render: interrupted; {kept_line()}", file=sys.stderr)
            raise


_CHILD: dict = {}


def _dask_view(job: dict, context: dict) -> tuple[dict, str, dict]:
    """A Dask task: render ``job``'s view in this worker thread's persistent child (Blender renders in
    a process's main thread only; :func:`jdr.cluster.call_in_child`)."""
    from jdr.cluster import call_in_child, task_threads

    return call_in_child("datagen.dataset:_child_view", job, threads=task_threads(context))


def _child_view(job: dict) -> tuple[dict, str, dict]:
    """In the child: render one view; keep the renderer and its scene for the next (same settings)."""
    from jdr.environment import PACKAGES, RENDER_PACKAGES, capture, environment_id

    from .render import Renderer, _quiet

    with _quiet(1):  # bpy, first imported in this child, logs its colour configuration on stdout
        import bpy  # noqa: F401
    threads = int(os.environ.get("JDR_CHILD_THREADS", "0"))
    settings = replace(RenderSettings(**job["settings"]), threads=threads)
    if _CHILD.get("settings") != settings:
        _CHILD.clear()
        environment = capture(PACKAGES + RENDER_PACKAGES)
        _CHILD.update(settings=settings, state={"renderer": Renderer(settings)}, environment=environment,
                      env_id=environment_id(environment))
    view = View(**job["view"])
    entry = _render_one(_CHILD["state"], Path(job["root"]), settings, view, scene_frames=job["scene_frames"],
                        board_pose=job["board_pose"], square=job["square"], env_id=_CHILD["env_id"],
                        kept=job["kept"])
    return entry, _CHILD["env_id"], _CHILD["environment"]


def _scene_frames(frames, view: View) -> int:
    return 0 if view.kind == "chessboard" else _frames_of(frames, view.scene)


def _record(own: dict, manifest_path: Path, view: View, entry: dict) -> None:
    own["files"][view.relpath] = entry
    own["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    _write_json(manifest_path, own)


def _render_one(state: dict, root: Path, settings: RenderSettings, view: View, *, scene_frames: int, board_pose,
                square: float, env_id: str, kept: dict | None) -> dict:
    """Render one view and return its manifest entry; ``state`` carries the Blender scene between
    calls (a scene is built only when the previous view was another scene's).

    ``kept`` is the entry of a view whose PNG stays and only its linear file is made.
    """
    from blender_scenes import _kit, load, scene_stream

    renderer = state["renderer"]
    if view.kind == "chessboard":
        if state.get("scene") != "chessboards":
            renderer.build_chessboard(square)
            state["scene"] = "chessboards"
        rotation, translation = (np.asarray(v, dtype=float) for v in board_pose)
        renderer.place_board(rotation, translation)
        seconds = renderer.render(root / view.relpath, samples=settings.board_samples,
                                  seed=settings.seed + view.index, denoise=settings.board_denoise)
        extra = {"board_rotation": rotation.tolist(), "board_translation_m": translation.tolist()}
    else:
        if state.get("scene") != view.scene:
            rng = np.random.default_rng([settings.seed, scene_stream(view.scene) + 2])
            state["setup"] = load(view.scene).build(rng, scene_frames)
            renderer.configure()
            state["scene"] = view.scene
        setup = state["setup"]
        pose = setup.poses[view.frame - 1]
        _kit.look_at(renderer.camera, pose)
        if view.kind == "fisheye":
            renderer.set_fisheye()
            # A panoramic camera's aperture (its depth of field) follows the camera's focal length. The
            # serial renderer met the first pose of a scene with a fresh camera (Blender's 50 mm) and every
            # later pose after the pinhole (16 mm); set explicitly, so that a view renders alike wherever it
            # is rendered (a Dask worker, a shard, a resumed run) and existing datasets regenerate byte for byte.
            renderer.camera.data.lens = BLENDER_DEFAULT_LENS_MM if view.frame == 1 else settings.focal_mm
        else:
            renderer.set_pinhole()
        renderer.set_depth_of_field(setup.focus_distance, setup.aperture_fstop)
        keep_png = kept is not None
        target = root / view.relpath
        if keep_png:  # only the linear file is missing: render again beside the PNG, keep the PNG
            target = target.with_name(f".{target.stem}.again.png")
        linear_rel = str(Path(view.relpath).with_suffix(".exr")) if settings.linear else None
        try:
            seconds = renderer.render(target, seed=settings.seed + view.index,
                                      linear_path=root / linear_rel if linear_rel else None)
            same = not keep_png or sha256_file(target) == kept["sha256"]
        finally:
            if keep_png:
                target.unlink(missing_ok=True)
        extra = {"pose": pose.as_dict(), "depth_of_field": setup.focus_distance is not None}
        if linear_rel:
            extra["linear"] = {"path": linear_rel, "sha256": sha256_file(root / linear_rel), "same_render": same}
        if keep_png:
            return dict(kept, **extra)
    return dict(kind=view.kind, scene=view.scene, frame=view.frame, seconds=round(seconds, 3),
                sha256=sha256_file(root / view.relpath), env_id=env_id, device=renderer.device, **extra)


def _intact(root: Path, relpath: str, entry: dict | None) -> bool:
    path = root / relpath
    return entry is not None and path.is_file() and sha256_file(path) == entry.get("sha256")


def _linear_intact(root: Path, entry: dict | None) -> bool:
    linear = (entry or {}).get("linear")
    return isinstance(linear, dict) and _intact(root, linear.get("path", ""), linear)


def linear_files(manifest: dict) -> dict[str, dict]:
    """The linear (OpenEXR) files a manifest lists: ``{relative path: its entry}``."""
    return {e["linear"]["path"]: e["linear"] for e in manifest["files"].values() if isinstance(e.get("linear"), dict)}


def merge_manifests(root: str | os.PathLike) -> Path:
    """Combine shard manifests into ``manifest.json`` (the shard files are kept)."""
    root = Path(root)
    merged = load_manifest(root)
    if merged is None:
        raise JdrInputError(f"{root}: no manifest to merge")
    merged.pop("shard", None)
    _write_json(root / "manifest.json", merged)
    write_card(root, merged)
    return root / "manifest.json"
