"""Shared fixtures: the York dataset (skipped when absent), small synthetic pairs, tiny rendered boards."""

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):  # `make test`: the cores shared among the suite's processes
    _share = str(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))
    for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, _share)
# An unreachable Dask address (the bad-input cases) is refused after 2 s, not 5: a scheduler on this machine answers
# in milliseconds.
os.environ.setdefault("JDR_DASK_CONNECT_S", "2")
#: The modules that take longest (about 20-150 s each in a 2-process run), started first: a parallel run that
#: left one of them for last would end with one process working and the others idle.
LONGEST_FIRST = ("datagen/test_calibrate.py", "jdr/methods/test_lan2020.py", "benchmark/test_bench.py",
                 "test_bad_input_corpus.py", "datagen/test_twins.py", "datagen/test_dataset.py",
                 "benchmark/test_demo.py", "test_startup.py", "benchmark/test_bench_dask.py",
                 "benchmark/test_citable.py", "benchmark/test_release.py", "test_docs.py")


def pytest_collection_modifyitems(config, items):
    """The modules of :data:`LONGEST_FIRST` first, in its order; the rest as collected (the sort is stable)."""
    rank = {f"tests/{name}": k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))


YORK = Path(os.environ.get("JDR_YORK", REPO.parent / "shared" / "york"))
KODAK = Path(os.environ.get("JDR_KODAK", REPO.parent / "shared" / "kodak24"))


@pytest.fixture(scope="session", autouse=True)
def _own_cache_folder(tmp_path_factory):
    """The bench's index cache (``benchmark._index_cache``) of this test run, not the user's."""
    os.environ["JDR_CACHE_DIR"] = str(tmp_path_factory.mktemp("jdr-cache"))


@pytest.fixture(scope="session")
def york_root() -> Path:
    if not (YORK / "fov160to16mm512px.mat").is_file():
        pytest.skip(f"York dataset not found at {YORK} (set JDR_YORK to its folder)")
    return YORK


@pytest.fixture(scope="session")
def kodak_root() -> Path:
    if not (KODAK / "kodim01.png").is_file():
        pytest.skip(f"Kodak24 not found at {KODAK} (set JDR_KODAK to its folder)")
    return KODAK


@pytest.fixture(scope="session")
def smooth_pair():
    from jdr.synthetic import synthetic_pair

    return synthetic_pair(128, 180.0, texture_name="smooth")


def assert_params_current(method: str, params: str) -> None:
    """A committed row's ``params`` are what today's ``method`` resolves to: the same options, and where the row
    records a code digest (rows of 0.3.0 on; 0.2.0's hold none), today's code's."""
    import json

    from benchmark._specs import current_params

    now, recorded = json.loads(current_params(method, params)), json.loads(params)
    digest = now.pop("code_sha256")
    assert digest and recorded.pop("code_sha256", digest) == digest, method  # today's code, where recorded
    assert now == recorded, method  # the same options


@pytest.fixture(scope="session")
def textured_pair():
    from jdr.synthetic import synthetic_pair

    return synthetic_pair(128, 180.0, texture_name="astronaut")


#: The tiny dataset in the layout ``jdr render`` writes: scene -> textures of its frames 0001, 0002.
TINY_SCENES = {"planes": ("astronaut", "coffee"), "smooth": ("smooth", "chelsea")}
TINY_SIZE = 64


def make_tiny_dataset(root: Path) -> Path:
    """Synthetic pairs (64 px, 180 deg) in the layout ``jdr render`` writes, with a calibration.h5."""
    from dataclasses import replace

    from jdr import write_image
    from jdr.maps import write_map
    from jdr.synthetic import synthetic_pair

    rmap = None
    for scene, textures in TINY_SCENES.items():
        for index, texture in enumerate(textures, start=1):
            fisheye, pinhole, rmap = synthetic_pair(TINY_SIZE, 180.0, texture_name=texture, supersample=2)
            write_image(root / scene / "fisheye" / f"{index:04d}.png", fisheye)
            write_image(root / scene / "perspective" / f"{index:04d}.png", pinhole)
    write_map(root / "calibration.h5", rmap, replace(rmap, kind="calibrated"))
    return root


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny_dataset"))


@pytest.fixture(scope="session")
def dask_cluster():
    """A Dask LocalCluster of 2 worker processes of 1 thread each (the --dask tests share it)."""
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed "
                                                            "(pip install -e '.[dask]')")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c


def shared_folder(tmp_path_factory, name: str, build) -> Path:
    """A folder ``build(folder)`` fills once per test run, shared by all its processes (pytest-xdist's workers).

    The first process to ask builds it under a file lock; the others wait, then read it. A build that fails
    leaves no folder, so the next process to ask tries again (and fails the same way, in its own test).
    """
    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the workers' base folders are siblings in the run's own folder
    root = base / f"shared-{name}"
    with FileLock(f"{root}.lock"):
        if not (root / ".complete").is_file():
            shutil.rmtree(root, ignore_errors=True)
            root.mkdir()
            try:
                build(root)
            except BaseException:
                shutil.rmtree(root, ignore_errors=True)
                raise
            (root / ".complete").touch()
    return root


@pytest.fixture(scope="session")
def boards(tmp_path_factory):
    """An equisolid 320 x 240 twin with 16 boards, and its boards as camera photos (the calibration tests)."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    return shared_folder(tmp_path_factory, "boards", _render_boards)


def _render_boards(root: Path) -> None:
    import cv2
    import numpy as np

    from datagen.dataset import render_dataset

    render_dataset(root / "data", preset="tiny", size="320x240", lens="equisolid", boards=16, progress=False)
    photos = root / "photos"
    photos.mkdir()
    rng = np.random.default_rng(5)
    for path in sorted((root / "data" / "chessboards").glob("*.png")):
        image = cv2.GaussianBlur(cv2.imread(str(path)).astype(np.float32), (0, 0), 0.8)
        image = np.clip(image + rng.normal(0, 3.0, image.shape), 0, 255).astype(np.uint8)
        cv2.imwrite(str(photos / f"IMG_{path.stem}.jpg"), image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    cv2.imwrite(str(photos / "IMG_scene.png"), cv2.imread(str(root / "data" / "box" / "fisheye" / "0001.png")))


