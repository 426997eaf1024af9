"""A dataset render run: options resolved into a :class:`RenderPlan`, then rendered, resumable.

:func:`render_dataset` resolves a preset (:mod:`datagen.presets`) and the command's
options into a frozen :class:`RenderPlan` (every check happens there, before
anything is written), then renders the views of its shard that are not already
done, serially or as tasks on a Dask cluster, recording each in the manifest
(:mod:`datagen.manifest`) as it finishes. Images are written to a temporary name
and renamed, and the manifest is rewritten (atomically) after every view, so an
interrupted run loses at most the view in flight. A dataset rendered before
linear files existed gains them on a re-run: the view is rendered again, the EXR
written, the PNG left as it is, and ``same_render`` records whether the new
render's PNG is byte-identical to the kept one.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from jdr.errors import JdrInputError
from jdr.files import check_output_dir, removed_if_left_empty, sha256_file

from .card import write_card
from .manifest import FORMAT, View, identity, intact, linear_intact, load_manifest, parse_shard, plan, write_manifest
from .presets import MAX_SIZE, PRESETS, frames_of
from .render import BOARD_SQUARES, DEVICES, RenderSettings

__all__ = ["RenderPlan", "resolve_plan", "render_dataset", "merge_manifests", "resolve_lens", "exact_map",
           "write_exact_map", "texture_files", "BLENDER_DEFAULT_LENS_MM"]

#: A new Blender camera's focal length (mm).
BLENDER_DEFAULT_LENS_MM = 50.0
#: The chessboard's square side (m).
SQUARE_M = 0.03


@dataclass(frozen=True)
class RenderPlan:
    """Everything a render run needs, resolved and checked: what to render, how, and where.

    Attributes
    ----------
    root : Path
        The dataset folder.
    preset : str
        The preset's name (recorded in the manifest).
    scenes : tuple of str
        The scenes rendered.
    frames : int or dict
        Poses per scene.
    boards : int
        Chessboard views.
    settings : RenderSettings
        How each view renders (lens, frame, samples, device).
    rendered_lens : object or None
        The lens Blender renders (a :mod:`jdr.cameras` model), None for the square equidistant default.
    twin_report : dict or None
        How the asked-for lens was matched by its Blender twin (:mod:`datagen.twin`).
    shard : tuple of int
        ``(K, N)``: this run renders the views whose index is ``K - 1`` modulo ``N``.
    poses : frozenset of int or None
        Render only these poses of each scene (and every chessboard); None: all of them. The dataset is the
        same (its manifest's identity does not name them): a later run without them completes it.
    dask : str or None
        A Dask scheduler's address or ``local:N`` (:mod:`jdr.cluster`).
    progress : bool
        Show a progress bar.
    texture_sha256 : tuple of str
        The digests of the ``--textures`` files, taken once.
    """

    root: Path
    preset: str
    scenes: tuple[str, ...]
    frames: int | dict
    boards: int
    settings: RenderSettings
    rendered_lens: object = None
    twin_report: dict | None = None
    shard: tuple[int, int] = (1, 1)
    poses: frozenset[int] | None = None
    dask: str | None = None
    progress: bool = True
    texture_sha256: tuple[str, ...] = ()  # the --textures files' digests (their contents define the dataset)

    @property
    def description(self) -> dict:
        """The manifest's ``settings``: the render settings with the plan's scenes, poses and boards."""
        described = dict(asdict(self.settings), preset=self.preset, scenes=list(self.scenes), frames=self.frames,
                         boards=self.boards, square_m=SQUARE_M,
                         board_squares=list(self.settings.board_squares or BOARD_SQUARES))
        if self.twin_report is not None:
            described["lens_twin"] = self.twin_report
        if self.texture_sha256:  # the files' contents define the dataset, not where they lie
            described["texture_sha256"] = list(self.texture_sha256)
        return described

    @property
    def manifest_path(self) -> Path:
        """The manifest of this run: ``manifest.json``, or its shard's."""
        k, n = self.shard
        return self.root / "manifest.json" if n == 1 else self.root / "manifests" / f"shard-{k}-of-{n}.json"

    def views(self) -> list[View]:
        """The views of this run's shard (and its poses), in plan order."""
        k, n = self.shard
        return [v for v in plan(self.scenes, self.frames, self.boards) if v.index % n == k - 1
                and (self.poses is None or v.kind == "chessboard" or v.frame in self.poses)]


@dataclass
class _Run:
    """A run in progress: its plan, the manifest it writes, and what is left to render."""

    plan: RenderPlan
    own: dict
    env_id: str
    todo: list[View]
    #: entries of views whose PNG is kept and only the linear file is made
    keep: dict = field(default_factory=dict)
    board_poses: list = field(default_factory=list)

    def record(self, view: View, entry: dict) -> None:
        """Enter a finished view in the manifest and write it."""
        self.own["files"][view.relpath] = entry
        self.own["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        write_manifest(self.plan.manifest_path, self.own)

    def kept_line(self) -> str:
        """What an interruption keeps, in words."""
        return (f"the {len(self.own['files'])} finished views in {self.plan.manifest_path.name} are kept; re-run to "
                "complete the dataset")


def render_dataset(out: str | os.PathLike, **options) -> dict:
    """Render (or complete) a dataset in ``out``; returns the manifest of this run's shard.

    ``options`` are the keywords of :func:`resolve_plan` (``preset``, ``scenes``, ``size``, ``lens``, ...).
    Ctrl-C (or SIGTERM) stops the run at once, even in the middle of a Blender render (see
    :func:`datagen.render.interruptible`): the views finished so far and the manifest are kept, and a
    re-run completes the rest.

    Raises
    ------
    JdrInputError
        Any option :func:`resolve_plan` refuses, no bpy, or an output folder holding a different dataset.
    """
    plan_ = resolve_plan(out, **options)
    _import_bpy()
    existing = load_manifest(plan_.root) if plan_.root.exists() else None
    if existing is not None and existing.get("identity") != identity(plan_.description):
        raise JdrInputError(f"{plan_.root}: holds a different dataset (its manifest's settings differ); "
                            "choose another --out")
    with removed_if_left_empty(plan_.root):  # a refusal after this (no GPU, no scheduler) leaves no empty --out
        run = _start(plan_, existing)
        _render(run)
        if plan_.shard[1] == 1:  # a shard's folder is described when the shards are merged
            write_exact_map(plan_.root, run.own)
            write_card(plan_.root, run.own)
        return run.own


def resolve_plan(out: str | os.PathLike, *, preset: str = "default", scenes=None, frames=None, boards=None,
                 size=None, fov_deg=None, samples=None, board_samples=None, seed=None, shard: str | None = None,
                 progress: bool = True, allow_large: bool = False, lens: str | None = None,
                 board_denoise: bool | None = None, linear: bool = True, device: str = "auto",
                 dask: str | None = None, threads: int = 0, fast: bool = False,
                 board: tuple[int, int] | None = None, twin: str = "auto", views=None, lens_random: bool = False,
                 textures=None, poses=None) -> RenderPlan:
    """The checked :class:`RenderPlan` of ``jdr render``'s options; nothing is written.

    ``size`` is the frame width (a square frame) or ``(W, H)`` / ``"WxH"``
    (for a ``kb:``/``ocam:`` lens, by default the calibration's own frame);
    ``twin`` ``"auto"`` (a Blender camera where one renders the lens exactly,
    else an equidistant master resampled through it) or ``"resampled"``
    (always the master, e.g. to measure its cost); ``board`` the chessboard's
    inner corners ``(cols, rows)`` (default 9 x 6; an odd x odd board has no
    orientation mark, like many printed ones); ``lens`` a lens of the
    :func:`jdr.cameras.parse_lens` grammar, rendered through its Blender twin
    (:mod:`datagen.twin`; the manifest records the lens asked for, the lens
    rendered and the fit's residual). ``linear`` writes each scene view's
    scene-linear RGB as OpenEXR beside its PNG (for ``jdr bench --protocol raw``);
    on a dataset without them, a re-run adds them. ``device`` is Cycles's
    (:func:`datagen.render.cycles_device`; each view's entry records the one used);
    ``threads`` its CPU threads (0: all cores); ``fast`` the
    :data:`datagen.render.FAST_LIGHT_PATHS` (another dataset). ``dask``
    (``ADDRESS`` or ``local:N``, :mod:`jdr.cluster`) renders every view as a task
    on a Dask cluster; this process alone writes the manifest, and the files are
    those of a serial run, byte for byte. ``--size`` above :data:`MAX_SIZE` needs
    ``allow_large``. ``views`` is the number of views of a per-view scene
    (``random``, :data:`blender_scenes.PER_VIEW`; ``frames`` by another name);
    ``lens_random`` draws every fisheye view's lens (:func:`datagen.lenses.random_lens`)
    and writes its exact map beside it (no chessboards: each lens is known);
    ``textures`` a folder of images the random scene's materials choose from.
    ``poses`` (``"1-3"``, ``"2,5"``) renders only those poses of each scene,
    out of the ``frames`` the plan spreads its poses over, and every chessboard:
    the same files, byte for byte, as the whole dataset's, which a later run
    without ``poses`` completes (e.g. to bench a few poses of a long preset).
    Without chessboards the dataset's ``calibration.h5`` is the exact map of the
    rendered lens (:func:`write_exact_map`).

    Raises
    ------
    JdrInputError
        Unknown preset or scene, invalid FOV, size or samples, a bad shard, poses, device or ``--dask``.
    """
    if preset not in PRESETS:
        raise JdrInputError(f"unknown preset '{preset}' (known: {', '.join(PRESETS)})")
    base = PRESETS[preset]
    lens = base.lens if lens is None else lens
    size, height = _resolve_size(size, lens)
    scenes = _resolve_scenes(base.scenes if scenes is None else scenes)
    settings = replace(base.render, **{k: v for k, v in dict(size=size, fov_deg=fov_deg, samples=samples,
                                                             board_samples=board_samples, seed=seed,
                                                             board_denoise=board_denoise).items() if v is not None},
                       linear=bool(linear), device=device, threads=int(threads),
                       fast=bool(fast) or base.render.fast)
    if board is not None:
        settings = _with_board(settings, board)
    if size is not None:  # --size sets the whole frame: one number is a square, whatever the preset's height
        settings = replace(settings, height=height)
    frames = _resolve_views(frames, views)
    frames = _resolve_frames(base.frames if frames is None else int(frames), scenes, preset, given=frames is not None)
    boards = base.boards if boards is None else int(boards)
    settings = _with_randomness(settings, scenes, boards, lens, lens_random, textures)
    _check_frame_and_counts(settings, frames, boards, scenes, allow_large)
    if twin not in ("auto", "resampled"):
        raise JdrInputError(f"--twin must be auto or resampled, got '{twin}'")
    if twin == "resampled" and lens is None:
        lens = "equidistant"
    rendered_lens, twin_report = resolve_lens(lens, settings.frame, fov_deg, settings.sensor_mm,
                                              default_fov=base.render.fov_deg, focal_mm=settings.focal_mm, twin=twin)
    if rendered_lens is not None:
        settings = replace(settings, lens=rendered_lens.to_dict(),
                           fov_deg=float(np.degrees(2 * rendered_lens.max_theta)), master=twin_report.get("master"))
    shard_ = parse_shard(shard)
    _check_where(settings, dask, shard_)
    return RenderPlan(root=check_output_dir(out), preset=preset, scenes=scenes, frames=frames, boards=boards,
                      settings=settings, rendered_lens=rendered_lens, twin_report=twin_report, shard=shard_,
                      poses=_resolve_poses(poses, frames, scenes), dask=dask, progress=progress,
                      texture_sha256=tuple(sha256_file(path) for path in settings.textures))


def _resolve_poses(poses, frames, scenes) -> frozenset[int] | None:
    """``--poses`` as pose numbers, each within 1 .. the most poses a scene of the plan has."""
    from jdr.datasets import parse_frames

    chosen = parse_frames(poses, option="--poses") if isinstance(poses, str) or poses is None else set(poses)
    if chosen is None:
        return None
    most = max(frames_of(frames, scene) for scene in scenes)
    if not chosen or min(chosen) < 1 or max(chosen) > most:
        raise JdrInputError(f"--poses must be within 1-{most} (the poses per scene), got "
                            f"{','.join(map(str, sorted(chosen))) or 'none'}")
    return frozenset(chosen)


def _resolve_size(size, lens: str | None) -> tuple[int | None, int | None]:
    """``--size`` as ``(width, height)``, height None for a square; a calibration's own frame when not given."""
    if size is None and lens is not None and lens.split(":")[0].lower() in ("kb", "ocam"):
        from jdr.cameras import parse_lens

        calibrated = parse_lens(lens)  # a calibration file renders at its own frame unless --size says otherwise
        size = f"{calibrated.width}x{calibrated.height}"
    if isinstance(size, str) and size.strip().isdigit():
        size = int(size)
    if size is None or isinstance(size, int):
        return size, None
    from jdr.cameras import parse_size

    width, height = parse_size(size, even=False)
    return width, None if height == width else height


def _resolve_scenes(scenes) -> tuple[str, ...]:
    from blender_scenes import SCENES

    scenes = tuple(scenes)
    unknown = [s for s in scenes if s not in SCENES]
    if unknown or not scenes:
        raise JdrInputError(f"unknown scene {', '.join(unknown) or '(none)'} (known: {', '.join(SCENES)})")
    return scenes


def _resolve_views(frames, views):
    """``--views`` is ``--frames`` by another name (the views of a per-view scene); both must agree."""
    if views is None:
        return frames
    if isinstance(views, bool) or not isinstance(views, (int, np.integer)) or views < 1:
        raise JdrInputError(f"--views must be a whole number >= 1, got {views!r}")
    if frames is not None and int(frames) != int(views):
        raise JdrInputError(f"--views {views} and --frames {frames} disagree; give one of them")
    return int(views)


def _with_randomness(settings: RenderSettings, scenes, boards: int, lens, lens_random: bool,
                     textures) -> RenderSettings:
    """The settings with ``--lens-random`` and ``--textures``, refused where they cannot apply."""
    from blender_scenes import PER_VIEW

    if lens_random:
        if lens is not None:
            raise JdrInputError(f"--lens-random draws every view's lens; it cannot go with --lens {lens}")
        if boards:
            raise JdrInputError(f"--lens-random: every view has its own lens, which {boards} chessboards cannot "
                                "calibrate (each view's exact map is written); give --boards 0")
        settings = replace(settings, lens_random=True)
    if textures is None:
        return settings
    if not any(s in PER_VIEW for s in scenes):
        raise JdrInputError(f"--textures: only the {', '.join(PER_VIEW)} scene uses texture images; the scenes "
                            f"here are {', '.join(scenes)}")
    return replace(settings, textures=texture_files(textures))


def texture_files(folder) -> tuple[str, ...]:
    """The image files of a ``--textures`` folder (absolute paths, sorted), each checked to decode.

    Raises
    ------
    JdrInputError
        No such folder, no image in it, or an image that does not decode (named).
    """
    import cv2

    from .warp import PHOTO_SUFFIXES

    root = Path(folder)
    if not root.is_dir():
        raise JdrInputError(f"{root}: {'is not a folder' if root.exists() else 'no such folder'} (--textures)")
    files = sorted(p.resolve() for p in root.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise JdrInputError(f"{root}: no texture images ({', '.join(PHOTO_SUFFIXES)}) (--textures)")
    for path in files:
        if cv2.imread(str(path), cv2.IMREAD_REDUCED_GRAYSCALE_8) is None:
            raise JdrInputError(f"{path}: not a readable image (--textures)")
    return tuple(str(p) for p in files)


def _with_board(settings: RenderSettings, board: tuple[int, int]) -> RenderSettings:
    cols, rows = (int(n) for n in board)
    if cols < 3 or rows < 3:
        raise JdrInputError(f"--board needs at least 3 x 3 inner corners, got {cols} x {rows}")
    if (cols + 1, rows + 1) != BOARD_SQUARES:
        return replace(settings, board_squares=(cols + 1, rows + 1))
    return settings


def _resolve_frames(frames, scenes: tuple[str, ...], preset: str, *, given: bool):
    """Poses per scene: the preset's (its entry for each scene) unless ``--frames`` was ``given``."""
    if given or not isinstance(frames, dict):
        return frames
    missing = [s for s in scenes if s not in frames]
    if missing:
        raise JdrInputError(f"preset '{preset}' has no pose count for {', '.join(missing)}; give --frames")
    return {s: frames[s] for s in scenes}


def _check_frame_and_counts(settings: RenderSettings, frames, boards: int, scenes, allow_large: bool) -> None:
    if not 0 < settings.fov_deg <= 360:
        raise JdrInputError(f"--fov must be in (0, 360] degrees, got {settings.fov_deg:g}")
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
    if min(frames_of(frames, s) for s in scenes) < 1 or boards < 0:
        raise JdrInputError(f"--frames must be >= 1 and boards >= 0, got {frames} and {boards}")


def _check_where(settings: RenderSettings, dask: str | None, shard: tuple[int, int]) -> None:
    """Threads, device and ``--dask`` (which excludes ``--shard``)."""
    if settings.threads < 0:
        raise JdrInputError(f"--threads must be >= 0 (0: all cores), got {settings.threads}")
    if settings.device not in DEVICES:
        raise JdrInputError(f"--device must be {', '.join(DEVICES)}; got '{settings.device}'")
    if dask is not None:
        from jdr.cluster import parse_dask

        parse_dask(dask)
        if shard[1] > 1:
            raise JdrInputError("--dask and --shard split the work two ways; give one of them")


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


def _import_bpy() -> None:
    from .render import interruptible

    try:
        # Ctrl-C inside bpy's native start-up raised KeyboardInterrupt half-way and crashed or hung Blender
        with interruptible("jdr render", lambda: "nothing was rendered"):
            import bpy  # noqa: F401
    except ImportError:
        raise JdrInputError("bpy is not installed: pip install bpy==5.3.0 (Python 3.13)") from None


def _versions() -> dict:
    import bpy

    import jdr

    return {"bpy": bpy.app.version_string, "jdr": jdr.__version__}


def _start(plan_: RenderPlan, existing: dict | None) -> _Run:
    """Open this run's manifest (a fresh one, or the one a previous run left) and find what is left to do."""
    from jdr.environment import PACKAGES, RENDER_PACKAGES, capture, environment_id

    from .render import board_poses

    root, settings = plan_.root, plan_.settings
    root.mkdir(parents=True, exist_ok=True)
    manifest_path = plan_.manifest_path
    manifest_path.parent.mkdir(parents=True, exist_ok=True)
    own = json.loads(manifest_path.read_text()) if manifest_path.is_file() else None
    if own is None:
        own = dict(format=FORMAT, identity=identity(plan_.description), settings=plan_.description,
                   versions=_versions(), shard=list(plan_.shard), files={})
    done = dict(existing["files"]) if existing else {}
    environment = capture(PACKAGES + RENDER_PACKAGES)
    env_id = environment_id(environment)
    own.setdefault("environments", {})[env_id] = environment
    views = plan_.views()
    whole = {v.relpath for v in views if intact(root, v.relpath, done.get(v.relpath))}
    needs_linear = {v.relpath for v in views if settings.linear and v.kind != "chessboard"
                    and not linear_intact(root, done.get(v.relpath))}
    todo = [v for v in views if v.relpath not in whole or v.relpath in needs_linear]
    rng_boards = np.random.default_rng([settings.seed, 1])
    poses = board_poses(rng_boards, plan_.boards, settings.fov_deg, SQUARE_M, lens=plan_.rendered_lens,
                        squares=settings.board_squares) if plan_.boards else []
    return _Run(plan_, own, env_id, todo, keep={rel: done[rel] for rel in whole & needs_linear}, board_poses=poses)


def _render(run: _Run) -> None:
    """Render the run's views, here or on the Dask cluster, with a progress bar."""
    from tqdm import tqdm

    from .render import Renderer, interruptible

    plan_ = run.plan
    k, n = plan_.shard
    bar = tqdm(run.todo if plan_.dask is None else None, total=len(run.todo), unit="view",
               disable=not plan_.progress, desc=f"render {plan_.root.name}" + (f" [{k}/{n}]" if n > 1 else "")
               + (f" [dask {plan_.dask}]" if plan_.dask else ""))
    if plan_.dask is None:
        with interruptible("jdr render", run.kept_line):
            renderer = Renderer(plan_.settings)  # the scene build and Cycles' device probe are native code too
            _render_views(run, bar, renderer)
    elif run.todo:
        _render_views_dask(run, bar)
    bar.close()


def _render_views(run: _Run, bar, renderer) -> None:
    state = {"renderer": renderer}
    for view in bar:
        bar.set_postfix_str(view.relpath)
        run.record(view, _render_one(state, run.plan.root, run.plan.settings, view, **_view_job(run, view)))


def _view_job(run: _Run, view: View) -> dict:
    """The keyword arguments of :func:`_render_one` for ``view`` beyond the renderer's state and settings."""
    return dict(scene_frames=_scene_frames(run.plan.frames, view),
                board_pose=run.board_poses[view.frame - 1] if view.kind == "chessboard" else None,
                square=SQUARE_M, env_id=run.env_id, kept=run.keep.get(view.relpath))


def _render_views_dask(run: _Run, bar) -> None:
    """Every view a task on the cluster (:func:`_dask_view`), in plan order.

    A worker meets the views of one scene one after another and builds each scene once;
    the manifest is written here as views finish.
    """
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    from jdr.cluster import connect

    root = run.plan.root
    with connect(run.plan.dask, root=root, write=True, needs=("bpy",)) as workers:
        futures = {_submit(workers, run, view): view for view in run.todo}
        try:
            for future in as_completed(futures):
                view = futures[future]
                try:
                    entry, env_id, environment = future.result()
                except KilledWorker:
                    raise RuntimeError(f"{root / view.relpath}: the view killed the Dask worker rendering it, "
                                       "on every worker tried") from None
                run.own.setdefault("environments", {})[env_id] = environment
                run.record(view, entry)
                bar.set_postfix_str(view.relpath, refresh=False)
                bar.update()
        except (KeyboardInterrupt, FutureCancelledError):
            print(f"\njdr render: interrupted; {run.kept_line()}", file=sys.stderr)
            raise


def _submit(workers, run: _Run, view: View):
    job = _view_job(run, view)
    job.pop("env_id")
    if job["board_pose"] is not None:
        job["board_pose"] = [np.asarray(a).tolist() for a in job["board_pose"]]
    job.update(settings=asdict(run.plan.settings), root=str(run.plan.root), view=asdict(view))
    return workers.client.submit(_dask_view, job, workers.task_context(), pure=False,
                                 key=f"jdr-render-{view.index:06d}-{uuid.uuid4().hex[:8]}")


_CHILD: dict = {}


def _dask_view(job: dict, context: dict) -> tuple[dict, str, dict]:
    """A Dask task: render ``job``'s view in this worker thread's persistent child.

    Blender renders in a process's main thread only (:func:`jdr.cluster.call_in_child`).
    """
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
    return 0 if view.kind == "chessboard" else frames_of(frames, view.scene)


def _render_one(state: dict, root: Path, settings: RenderSettings, view: View, *, scene_frames: int, board_pose,
                square: float, env_id: str, kept: dict | None) -> dict:
    """Render one view and return its manifest entry.

    ``state`` carries the Blender scene between calls (a scene is built only when the previous view was another
    scene's).

    ``kept`` is the entry of a view whose PNG stays and only its linear file is made.
    """
    from blender_scenes import _kit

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
        setup, pose, fresh = _scene_setup(state, renderer, settings, view, scene_frames)
        _kit.look_at(renderer.camera, pose)
        own_lens = None
        if view.kind == "fisheye":
            own_lens = _view_lens(renderer, root, settings, view)
            # A panoramic camera's aperture (its depth of field) follows the camera's focal length. The
            # serial renderer met the first pose of a scene with a fresh camera (Blender's 50 mm) and every
            # later pose after the pinhole (16 mm); set explicitly, so that a view renders alike wherever it
            # is rendered (a Dask worker, a shard, a resumed run) and existing datasets regenerate byte for byte.
            renderer.camera.data.lens = BLENDER_DEFAULT_LENS_MM if fresh else settings.focal_mm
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
        extra = {"pose": pose.as_dict(), "depth_of_field": setup.focus_distance is not None, **(own_lens or {})}
        if setup.notes:
            extra["scene_notes"] = setup.notes
        if linear_rel:
            extra["linear"] = {"path": linear_rel, "sha256": sha256_file(root / linear_rel), "same_render": same}
        if keep_png:
            return dict(kept, **extra)
    return dict(kind=view.kind, scene=view.scene, frame=view.frame, seconds=round(seconds, 3),
                sha256=sha256_file(root / view.relpath), env_id=env_id, device=renderer.device, **extra)


def _scene_setup(state: dict, renderer, settings: RenderSettings, view: View, scene_frames: int):
    """The scene of ``view`` (built when the previous view's was another), its pose, and whether it is new.

    A scene of :data:`blender_scenes.PER_VIEW` is built for every frame from ``(seed, stream, frame)``;
    the others once, for all their poses, from ``(seed, stream)``. "New" is a scene's first pose (the
    camera Blender made with it), which sets the fisheye camera's focal length (see :func:`_render_one`).
    """
    from blender_scenes import PER_VIEW, load, scene_stream

    per_view = view.scene in PER_VIEW
    key = (view.scene, view.frame) if per_view else view.scene
    # Cycles's persistent data gives a per-view scene's fisheye other pixels when its pinhole rendered first
    # (a Dask worker may meet the two in either order): the fisheye then gets the scene built afresh.
    after_pinhole = per_view and view.kind == "fisheye" and state.get("last_kind", "fisheye") != "fisheye"
    state["last_kind"] = view.kind
    if state.get("scene") != key or after_pinhole:
        stream = [settings.seed, scene_stream(view.scene) + 2] + ([view.frame] if per_view else [])
        module = load(view.scene)
        rng = np.random.default_rng(stream)
        state["setup"] = (module.build_view(rng, images=settings.textures) if per_view
                          else module.build(rng, scene_frames))
        renderer.configure()
        if per_view:  # its two views render in under 2 s each, where keeping the scene between them saves 25 %
            renderer.bpy.context.scene.render.use_persistent_data = True  # (same files, fisheye first: measured)
        state["scene"] = key
    setup = state["setup"]
    return setup, setup.poses[0 if per_view else view.frame - 1], per_view or view.frame == 1


def _view_lens(renderer, root: Path, settings: RenderSettings, view: View) -> dict | None:
    """Point the renderer's fisheye at the view's lens; with ``--lens-random``, draw it and write its map.

    Returns the manifest entry's lens fields (the lens drawn, the lens rendered, the map file), or None.
    """
    if not settings.lens_random:
        renderer.set_fisheye()
        return None
    from blender_scenes import scene_stream
    from jdr.maps import lens_map, write_map

    from .lenses import LENS_STREAM, random_lens
    from .twin import twin_for

    rng = np.random.default_rng([settings.seed, LENS_STREAM, scene_stream(view.scene), view.frame])
    drawn = random_lens(rng, settings.frame)
    rendered, report = twin_for(drawn, sensor_mm=settings.sensor_mm, focal_mm=settings.focal_mm)
    renderer.set_fisheye(rendered.to_dict(), master=report.get("master"))
    map_rel = f"{view.scene}/maps/{view.frame:04d}.h5"
    exact = lens_map(rendered, focal_mm=settings.focal_mm, sensor_mm=settings.sensor_mm)
    (root / map_rel).parent.mkdir(parents=True, exist_ok=True)
    write_map(root / map_rel, exact)
    return {"lens": drawn.to_dict(), "lens_camera": report.get("camera"),
            "map": {"path": map_rel, "sha256": sha256_file(root / map_rel)}}


def exact_map(settings: dict):
    """The exact reverse map of a dataset's one lens (its manifest's ``settings``), or None.

    None where the dataset has chessboards (``jdr calibrate`` makes its map) or a lens per view
    (its maps lie beside the views).
    """
    from jdr.cameras import Equidistant, lens_from_dict
    from jdr.maps import lens_map

    if settings.get("boards") or settings.get("lens_random"):
        return None
    width, height = settings["size"], settings.get("height") or settings["size"]
    lens = lens_from_dict(settings["lens"]) if settings.get("lens") else Equidistant(width, height,
                                                                                       settings["fov_deg"])
    return lens_map(lens, focal_mm=settings["focal_mm"], sensor_mm=settings["sensor_mm"])


def write_exact_map(root: Path, manifest: dict) -> Path | None:
    """A dataset without chessboards gets the exact map of its lens (:func:`exact_map`) as ``calibration.h5``.

    Both groups (``analytic``, and ``calibrated``, since nothing was calibrated) hold the map of
    the lens that was rendered, so :class:`jdr.datasets.PairedDataset`, ``jdr bench`` and the loader
    read the folder as they read a calibrated one. None (nothing written) where :func:`exact_map` is None.
    """
    from jdr.maps import write_known_lens_map

    exact = exact_map(manifest["settings"])
    return None if exact is None else write_known_lens_map(root / "calibration.h5", exact)


def merge_manifests(root: str | os.PathLike) -> Path:
    """Combine shard manifests into ``manifest.json`` (the shard files are kept)."""
    root = Path(root)
    merged = load_manifest(root)
    if merged is None:
        raise JdrInputError(f"{root}: no manifest to merge")
    merged.pop("shard", None)
    write_manifest(root / "manifest.json", merged)
    write_exact_map(root, merged)
    write_card(root, merged)
    return root / "manifest.json"
