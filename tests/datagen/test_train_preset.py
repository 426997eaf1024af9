"""``jdr render --preset train`` on tiny real renders: a fresh scene and lens per view, reproducible from
(seed, view), each view's exact map beside it, read by the loader and the benchmark; and its bad input."""

import json

import cv2
import numpy as np
import pytest

pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

import jdr  # noqa: E402
from datagen.dataset import render_dataset  # noqa: E402
from jdr.cli import main  # noqa: E402
from jdr.datasets import PairedDataset, dataset_fingerprint  # noqa: E402
from jdr.files import sha256_file  # noqa: E402
from jdr.learn.data import Patches  # noqa: E402
from jdr.maps import read_map  # noqa: E402

SMALL = dict(preset="train", size=96, samples=4, progress=False)


@pytest.fixture(scope="module")
def lens_random(tmp_path_factory):
    root = tmp_path_factory.mktemp("train") / "random"
    render_dataset(root, views=2, lens_random=True, **SMALL)
    return root


def test_every_view_is_a_fresh_scene_through_its_own_lens(lens_random):
    manifest = json.loads((lens_random / "manifest.json").read_text())
    fisheyes = [manifest["files"][f"random/fisheye/000{k}.png"] for k in (1, 2)]
    assert fisheyes[0]["lens"] != fisheyes[1]["lens"]
    assert fisheyes[0]["scene_notes"] != fisheyes[1]["scene_notes"]
    first, second = (jdr.read_image(lens_random / "random" / "perspective" / f"000{k}.png") for k in (1, 2))
    assert first.std() > 0.02 and second.std() > 0.02 and jdr.metrics.psnr(first, second) < 20
    for entry in fisheyes:
        rmap = read_map(lens_random / entry["map"]["path"])
        assert rmap.lens["model"] == entry["lens"]["model"] and sha256_file(lens_random / entry["map"]["path"]) == \
            entry["map"]["sha256"]
    assert not (lens_random / "calibration.h5").exists() and not list(lens_random.rglob(".*.tmp*"))
    assert main(["verify", str(lens_random)]) == 0


def test_each_view_lines_up_with_its_own_map(lens_random):
    """The fisheye remapped through its own map is the pinhole render; half a pixel off is clearly worse."""
    data = PairedDataset(lens_random)
    assert data.per_pair_maps and data.map_path is None
    for frame in data.frames("random"):
        pair = data.load("random", frame)
        mask = pair.map.mask(pair.fisheye.shape[:2])
        remapped = np.clip(jdr.maps.remap(pair.fisheye, pair.map.map_x, pair.map.map_y, interpolation="cubic"), 0, 1)
        shifted = np.clip(jdr.maps.remap(pair.fisheye, pair.map.map_x + 0.5, pair.map.map_y + 0.5,
                                         interpolation="cubic"), 0, 1)
        aligned = jdr.metrics.psnr(pair.pinhole, remapped, mask)
        assert aligned > 24 and aligned > jdr.metrics.psnr(pair.pinhole, shifted, mask) + 1.0


def test_a_view_is_the_same_bytes_whatever_else_the_dataset_holds(lens_random, tmp_path):
    """View k depends on (seed, k) alone: a longer dataset of the same seed repeats the shorter one's views."""
    longer = tmp_path / "longer"
    render_dataset(longer, views=3, lens_random=True, **SMALL)
    short, long_ = (json.loads((r / "manifest.json").read_text())["files"] for r in (lens_random, longer))
    for relpath, entry in short.items():
        assert long_[relpath]["sha256"] == entry["sha256"], relpath
        if "map" in entry:
            assert np.array_equal(read_map(longer / entry["map"]["path"]).map_x,
                                  read_map(lens_random / entry["map"]["path"]).map_x)
    assert len(long_) == 6 and long_["random/fisheye/0003.png"]["sha256"] not in {e["sha256"] for e in short.values()}


def test_the_loader_and_the_benchmark_read_each_pairs_own_map(lens_random, tmp_path, capsys):
    patches = Patches(lens_random, patch=32, patches=12, seed=3)
    data = PairedDataset(lens_random)
    for sample in patches:
        own = data.map_of(sample.scene, sample.frame)
        oy, ox = sample.origin
        assert np.array_equal(sample.map_x + sample.window[1], own.map_x[oy:oy + 32, ox:ox + 32])
        assert np.array_equal(sample.map_y + sample.window[0], own.map_y[oy:oy + 32, ox:ox + 32])
    assert {s.frame for s in patches} == {"0001", "0002"}
    out = tmp_path / "bench.csv"
    assert main(["bench", "--data", str(lens_random), "--methods", "bilinear", "--sigmas", "0", "--out", str(out),
                 "--quiet"]) == 0
    rows = list(__import__("csv").DictReader(out.open()))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert {r["dataset_id"] for r in rows} == {dataset_fingerprint(data)}
    # each row is that pair's own map's result, measured here again
    for row in rows:
        pair = data.load(row["scene"], row["frame"])
        out_rgb = jdr.rectify(jdr.cfa.mosaic(pair.fisheye, "RGGB"), pair.map.map_x, pair.map.map_y, method="bilinear")
        assert float(row["psnr"]) == pytest.approx(jdr.metrics.psnr(pair.pinhole, out_rgb, pair.map.mask()), abs=0.01)


def test_one_lens_without_chessboards_writes_its_exact_map_and_texture_files_count(tmp_path):
    textures = tmp_path / "textures"
    textures.mkdir()
    rng = np.random.default_rng(0)
    for k in range(2):
        cv2.imwrite(str(textures / f"t{k}.png"), rng.integers(0, 256, (32, 32, 3), dtype=np.uint8))
    root = tmp_path / "one_lens"
    render_dataset(root, views=1, textures=str(textures), **dict(SMALL, size=64, samples=2))
    manifest = json.loads((root / "manifest.json").read_text())
    assert len(manifest["identity"]["texture_sha256"]) == 2
    exact = jdr.maps.lens_map(jdr.cameras.Equidistant(64, 64, 180.0))
    for kind in ("analytic", "calibrated"):
        assert np.array_equal(read_map(root / "calibration.h5", kind=kind).map_x, exact.map_x)
    assert main(["verify", str(root)]) == 0
    # another texture is another dataset: refused, and the folder kept as it was
    cv2.imwrite(str(textures / "t0.png"), rng.integers(0, 256, (32, 32, 3), dtype=np.uint8))
    before = sha256_file(root / "manifest.json")
    with pytest.raises(jdr.JdrInputError, match="different dataset"):
        render_dataset(root, views=1, textures=str(textures), **dict(SMALL, size=64, samples=2))
    assert sha256_file(root / "manifest.json") == before


@pytest.mark.parametrize("extra, message", [
    (["--views", "0"], "--views must be a whole number >= 1"),
    (["--views", "2", "--frames", "3"], "disagree"),
    (["--lens-random", "--boards", "4"], "give --boards 0"),
    (["--lens-random", "--lens", "equisolid"], "cannot go with --lens"),
    (["--textures", "{empty}"], "no texture images"),
    (["--textures", "{broken}"], "not a readable image"),
    (["--textures", "{missing}"], "no such folder"),
    (["--preset", "default", "--textures", "{images}"], "only the random scene uses texture images"),
])
def test_bad_train_arguments_are_one_line_and_exit_2(tmp_path, capsys, extra, message):
    for name in ("empty", "broken", "images"):
        (tmp_path / name).mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no pictures here")
    (tmp_path / "broken" / "a.png").write_bytes(b"\x89PNG not really")
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.zeros((8, 8, 3), np.uint8))
    extra = [e.format(empty=tmp_path / "empty", broken=tmp_path / "broken", missing=tmp_path / "missing",
                      images=tmp_path / "images") for e in extra]
    out = tmp_path / "out"
    argv = ["render", "--out", str(out), "--preset", "train", "--quiet", *extra]
    if extra[:2] == ["--preset", "default"]:
        argv = ["render", "--out", str(out), "--quiet", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_a_dask_render_of_random_views_is_the_serial_render_byte_for_byte(lens_random, tmp_path):
    """Each random view (its scene and its lens) is built where it renders: two Dask workers give the same files."""
    pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install -e '.[dask]')")
    dask = tmp_path / "dask"
    render_dataset(dask, views=2, lens_random=True, dask="local:2", **SMALL)
    serial, parallel = (json.loads((r / "manifest.json").read_text())["files"] for r in (lens_random, dask))
    assert {r: e["sha256"] for r, e in parallel.items()} == {r: e["sha256"] for r, e in serial.items()}
    for relpath, entry in serial.items():
        if "map" in entry:
            assert np.array_equal(read_map(dask / entry["map"]["path"]).map_y,
                                  read_map(lens_random / entry["map"]["path"]).map_y)
            assert parallel[relpath]["lens"] == entry["lens"]


def test_a_worker_that_meets_a_pinhole_before_its_fisheye_renders_the_serial_bytes(lens_random, tmp_path):
    """A Dask child renders views in the order it is given them: pinhole then fisheye is the serial render.

    (With Cycles's persistent data kept from the pinhole, the fisheye came out with other pixels: a
    ``--dask`` render under load differed from the serial one in about 1 of 3 runs.)
    """
    from datagen import dataset
    from datagen.render import Renderer

    plan = dataset.resolve_plan(tmp_path / "random", views=2, lens_random=True, **SMALL)
    run = dataset._start(plan, None)
    views = {v.relpath: v for v in run.todo}
    state = {"renderer": Renderer(plan.settings)}
    serial = json.loads((lens_random / "manifest.json").read_text())["files"]
    for relpath in ("random/perspective/0002.png", "random/fisheye/0002.png", "random/perspective/0001.png",
                    "random/fisheye/0001.png"):
        entry = dataset._render_one(state, plan.root, plan.settings, views[relpath],
                                    **dataset._view_job(run, views[relpath]))
        assert entry["sha256"] == serial[relpath]["sha256"], relpath
