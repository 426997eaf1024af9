"""Lens twins in Blender and calibration from chessboard photos, on real (tiny) renders.

Each lens kind renders a 320 x 240 pair of the box scene through its Blender twin; the fisheye
remapped with the dataset's analytic map must line up with the pinhole render
(SPEC section 6: <= 0.1 px by phase correlation; at 16 samples per pixel, since 4 leave
shifts of up to 0.12 px from render noise alone on the box scene). Chessboard "photos" are
twin renders made worse the way a camera makes them (blur, noise, JPEG).
"""

import json
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

import jdr  # noqa: E402
from datagen.dataset import render_dataset  # noqa: E402
from jdr.cameras import Equisolid, KannalaBrandt, lens_from_dict, read_calibration, write_opencv_yaml  # noqa: E402
from jdr.cli import main  # noqa: E402
from jdr.maps import lens_map, read_map  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "jdr"))
from test_cameras import KB_D, _ocam_lens, _write_ocam  # noqa: E402

FRAME = "320x240"


def _lens_files(root: Path) -> dict:
    kb = KannalaBrandt([[260.0, 0, 321.0], [0, 259.5, 238.0], [0, 0, 1]], KB_D, 640, 480)  # scaled to 320 x 240
    return {"equidistant": "equidistant", "equisolid": "equisolid", "stereographic": "stereographic",
            "polynomial": "polynomial:0,-0.0785398,0.0001,0,0",
            "kb": f"kb:{write_opencv_yaml(root / 'kb.yaml', kb)}",
            "ocam": f"ocam:{_write_ocam(root / 'calib_results.txt', _ocam_lens())}"}


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    root = tmp_path_factory.mktemp("twins")
    out = {}
    for name, spec in _lens_files(root).items():
        render_dataset(root / name, preset="tiny", scenes=["box"], size=FRAME, lens=spec, boards=0, samples=16,
                       linear=False,  # the sRGB views are what the twins are checked on
                       progress=False)
        out[name] = root / name
    return out


def _grey(image):
    return cv2.cvtColor(image.astype(np.float32), cv2.COLOR_RGB2GRAY).astype(np.float64)


@pytest.mark.parametrize("name", ["equidistant", "equisolid", "stereographic", "polynomial", "kb", "ocam"])
def test_twin_render_matches_its_lens_map(twins, name):
    root = twins[name]
    settings = json.loads((root / "manifest.json").read_text())["settings"]
    twin = settings["lens_twin"]
    assert twin["spec"].split(":")[0] in name or name == "polynomial"
    assert twin["fit_residual_px"] < 2.0 and "fit_residual_target_px" in twin or twin["fit_residual_px"] == 0.0
    lens = lens_from_dict(settings["lens"])
    assert lens.size == (320, 240)
    rmap = lens_map(lens)
    for scene in ("box",):  # the lens, not the scene, decides the alignment (the boards' set renders teddy too)
        fisheye = jdr.read_image(root / scene / "fisheye" / "0001.png")
        pinhole = jdr.read_image(root / scene / "perspective" / "0001.png")
        assert fisheye.shape == pinhole.shape == (240, 320, 3)
        remapped = np.clip(jdr.maps.remap(fisheye, rmap.map_x, rmap.map_y, interpolation="cubic"), 0, 1)
        (dx, dy), response = cv2.phaseCorrelate(_grey(remapped), _grey(pinhole),
                                                cv2.createHanningWindow((320, 240), cv2.CV_64F))
        assert response > 0.5 and np.hypot(dx, dy) <= 0.1, (scene, dx, dy)
        # half a pixel off is visibly worse: the test can tell a wrong lens from the right one
        shifted = np.clip(jdr.maps.remap(fisheye, rmap.map_x + 0.5, rmap.map_y, interpolation="cubic"), 0, 1)
        assert jdr.metrics.psnr(pinhole, remapped, rmap.mask()) > jdr.metrics.psnr(pinhole, shifted, rmap.mask())


def test_twin_manifest_records_the_requested_lens(twins):
    settings = json.loads((twins["kb"] / "manifest.json").read_text())["settings"]
    requested = lens_from_dict(settings["lens_twin"]["requested"])
    assert isinstance(requested, KannalaBrandt) and requested.size == (320, 240)  # scaled from 640 x 480
    # off-centre, fx != fy: no Blender camera is this lens, so it renders exactly through a master view
    assert settings["lens_twin"]["camera"] == "RESAMPLED_EQUIDISTANT"
    assert lens_from_dict(settings["lens"]) == requested and settings["lens_twin"]["centre_shift_px"] == [0.0, 0.0]
    master = settings["master"]
    assert master["size"] % 2 == 0 and master["size"] > 2 * 320 and 170 < master["fov_deg"] < 200
    identity = json.loads((twins["kb"] / "manifest.json").read_text())["identity"]
    assert identity["height"] == 240 and identity["lens"] == settings["lens"] and identity["master"] == master
    stereo = json.loads((twins["stereographic"] / "manifest.json").read_text())["settings"]
    assert stereo["lens_twin"]["camera"] == "FISHEYE_LENS_POLYNOMIAL" and stereo.get("master") is None
    eq = json.loads((twins["equisolid"] / "manifest.json").read_text())["settings"]["lens_twin"]
    assert eq["camera"] == "FISHEYE_EQUISOLID" and eq["fit_residual_px"] == 0.0


def _map_error(path, truth):
    calibrated = read_map(path, kind="calibrated")
    mask = truth.mask()
    err = np.hypot(calibrated.map_x - truth.map_x, calibrated.map_y - truth.map_y)[mask]
    return float(np.sqrt(np.mean(err ** 2)))


def test_calibrate_a_twin_dataset_recovers_its_lens(boards):
    assert main(["calibrate", str(boards / "data"), "--yaml", str(boards / "twin.yaml")]) == 0
    written = read_calibration(boards / "twin.yaml")
    with h5py.File(boards / "data" / "calibration.h5") as handle:
        assert np.array_equal(written.K, handle["calibrated/K"][()]) and written.size == (320, 240)
    with h5py.File(boards / "data" / "calibration.h5") as handle:
        analytic = lens_from_dict(json.loads(handle["analytic"].attrs["lens"]))
        attrs = dict(handle["calibration"].attrs)
    assert analytic == Equisolid(320, 240, 180)
    assert attrs["map_rms_px"] < 0.5 and attrs["boards_used"] >= 12
    assert _map_error(boards / "data" / "calibration.h5", lens_map(analytic)) == pytest.approx(attrs["map_rms_px"],
                                                                                              rel=1e-5)


def test_a_calibration_jdr_wrote_renders_as_its_twin(boards, tmp_path):
    """Issue 24: the Kannala-Brandt fit of an equisolid 180 deg render is no Blender camera (its polynomial
    misses by over 1 px, and it was refused); it renders exactly through a resampled master view."""
    from datagen.twin import twin_for

    yaml = boards / "twin.yaml"
    if not yaml.is_file():
        assert main(["calibrate", str(boards / "data"), "--yaml", str(yaml)]) == 0
    _, report = twin_for(read_calibration(yaml))
    assert report["camera"] == "RESAMPLED_EQUIDISTANT" and report["polynomial_residual_px"] > 0.5
    root = tmp_path / "kb_twin"
    render_dataset(root, preset="tiny", scenes=["box"], lens=f"kb:{yaml}", boards=0, samples=16, progress=False)
    settings = json.loads((root / "manifest.json").read_text())["settings"]
    lens = lens_from_dict(settings["lens"])
    assert lens == read_calibration(yaml)  # the calibration itself, not a centred approximation
    rmap = lens_map(lens)
    fisheye = jdr.read_image(root / "box" / "fisheye" / "0001.png")
    pinhole = jdr.read_image(root / "box" / "perspective" / "0001.png")
    remapped = np.clip(jdr.maps.remap(fisheye, rmap.map_x, rmap.map_y, interpolation="cubic"), 0, 1)
    (dx, dy), response = cv2.phaseCorrelate(_grey(remapped), _grey(pinhole),
                                            cv2.createHanningWindow((320, 240), cv2.CV_64F))
    assert response > 0.5 and np.hypot(dx, dy) <= 0.1, (dx, dy)
    # the scene-linear file is the same master, resampled the same way
    from jdr.files import read_linear
    from jdr.isp import srgb_encode

    linear = read_linear(root / "box" / "fisheye" / "0001.exr")
    assert linear.shape == fisheye.shape
    assert jdr.metrics.psnr(fisheye, np.clip(srgb_encode(linear), 0, 1)) > 35


def test_resampling_a_master_reproduces_a_function_of_the_ray():
    """The master's geometry, alone: a smooth function of the ray direction drawn into an equidistant master
    and resampled through a Kannala-Brandt lens equals the same function averaged over each target pixel."""
    from datagen.twin import master_plan, resample_master
    from jdr.cameras import Equidistant

    def pattern(rays):
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        return np.stack([0.5 + 0.4 * np.sin(7 * x + 3 * y), 0.5 + 0.4 * np.cos(5 * y - 2 * z), 0.5 + 0.3 * x * y], -1)

    lens = KannalaBrandt([[130.0, 0, 160.5], [0, 129.7, 119.0], [0, 0, 1]], KB_D, 320, 240)
    plan = master_plan(lens)
    side = plan["size"]
    v, u = np.mgrid[0:side, 0:side].astype(np.float64)
    master = np.nan_to_num(pattern(Equidistant(side, side, plan["fov_deg"]).unproject(u, v)))
    out = resample_master(master, lens, plan["fov_deg"])
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    offsets = (np.arange(3) + 0.5) / 3 - 0.5
    truth = sum(pattern(lens.unproject(u + dx, v + dy)) for dy in offsets for dx in offsets) / 9
    assert out.shape == (240, 320, 3) and np.abs(out - truth).max() < 1e-3


def test_calibrate_from_photos_recovers_the_true_lens(boards, capsys):
    out, yaml = boards / "camera.h5", boards / "camera.yaml"
    assert main(["calibrate", "--images", str(boards / "photos"), "--board", "9x6", "--square", "0.03",
                 "--out", str(out), "--yaml", str(yaml), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "IMG_scene.png: no board found (skipped)" in printed
    assert printed.count("board found, reprojection RMS") >= 12
    truth = Equisolid(320, 240, 180)
    assert _map_error(out, lens_map(truth)) < 0.6
    with h5py.File(out) as handle:
        K = handle["calibrated/K"][()]
        assert handle["calibrated/map_x"].shape == (240, 320)
        assert handle["calibration/corners"].shape == (17, 54, 2)
        assert handle["calibration"].attrs["image_width"] == 320 and handle["calibration"].attrs["image_height"] == 240
        assert [f.decode() for f in handle["calibration/files"][()]][-1] == "IMG_scene.png"
    # near the axis the equisolid lens is f = W / (4 sin 45 deg) px per radian
    assert K[0, 0] == pytest.approx(320 / (4 * np.sin(np.pi / 4)), abs=0.5)
    assert K[0, 2] == pytest.approx(159.5, abs=0.5) and K[1, 2] == pytest.approx(119.5, abs=0.5)
    storage = cv2.FileStorage(str(yaml), cv2.FILE_STORAGE_READ)
    assert np.array_equal(storage.getNode("camera_matrix").mat(), K)
    storage.release()
    assert read_calibration(yaml).size == (320, 240)


def _refused(capsys, argv, message, *outputs):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    for path in outputs:
        assert not Path(path).exists()


def test_calibrate_images_bad_input(boards, tmp_path, capsys):
    photos = sorted((boards / "photos").glob("IMG_0*.jpg"))
    out = tmp_path / "c.h5"
    base = ["calibrate", "--quiet", "--images"]
    _refused(capsys, base + [str(boards / "photos"), "--board", "12x9", "--square", "0.03", "--out", str(out)],
             "no photo shows a 12 x 9 board", out)
    few = tmp_path / "few"
    few.mkdir()
    for path in photos[:3]:
        (few / path.name).write_bytes(path.read_bytes())
    _refused(capsys, base + [str(few), "--board", "9x6", "--square", "0.03", "--out", str(out)],
             "found in 3 of 3 photos", out)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "a.jpg").write_bytes(photos[0].read_bytes())
    cv2.imwrite(str(mixed / "b.jpg"), np.zeros((100, 120, 3), np.uint8))
    _refused(capsys, base + [str(mixed), "--board", "9x6", "--square", "0.03", "--out", str(out)],
             "120 x 100 px, but a.jpg is 320 x 240", out)
    cv2.imwrite(str(mixed / "b.jpg"), np.zeros((320, 240, 3), np.uint8))
    _refused(capsys, base + [str(mixed), "--board", "9x6", "--square", "0.03", "--out", str(out)],
             "240 x 320 px, but a.jpg is 320 x 240; one calibration needs photos of one size; this one was "
             "turned by software", out)
    (mixed / "b.jpg").write_bytes(b"not a jpeg")
    _refused(capsys, base + [str(mixed), "--board", "9x6", "--square", "0.03", "--out", str(out)],
             "b.jpg: not a readable image", out)
    _refused(capsys, base + [str(tmp_path / "none"), "--board", "9x6", "--square", "0.03", "--out", str(out)],
             "no such folder of photos", out)
    _refused(capsys, base + [str(few), "--board", "9by6", "--square", "0.03", "--out", str(out)], "COLSxROWS", out)
    _refused(capsys, base + [str(few), "--board", "9x6", "--out", str(out)], "--images needs --square", out)
    _refused(capsys, base + [str(few), "--board", "9x6", "--square", "0.03", "--out", str(tmp_path / "c.txt")],
             "output must be one of .h5", out)
    _refused(capsys, ["calibrate", str(boards / "data"), "--board", "9x6"], "--board applies to --images")
    _refused(capsys, ["calibrate", str(boards / "data"), "--yaml", str(tmp_path / "k.txt")], "output must be one of")
    _refused(capsys, ["calibrate"], "give a dataset folder")


def test_bench_runs_on_a_non_square_twin(boards, tmp_path):
    from benchmark.bench import read_results

    data = boards / "data"
    if not (data / "calibration.h5").is_file():
        assert main(["calibrate", str(data)]) == 0
    out = tmp_path / "twin.csv"
    assert main(["bench", "--data", str(data), "--methods", "bilinear,nlm,joint", "--sigmas", "15", "--quiet",
                 "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert {(r["width"], r["height"]) for r in rows} == {("320", "240")}
    psnr = {r["method"]: float(r["psnr"]) for r in rows if r["scene"] == "box"}
    assert psnr["joint"] > psnr["bilinear"] + 0.5 and psnr["nlm"] > psnr["bilinear"] + 0.5


def test_a_calibration_file_renders_at_its_own_frame(tmp_path):
    kb = KannalaBrandt([[130.0, 0, 160.5], [0, 129.75, 119.0], [0, 0, 1]], KB_D, 320, 240).scaled(160, 120)
    spec = f"kb:{write_opencv_yaml(tmp_path / 'small.yaml', kb)}"
    render_dataset(tmp_path / "data", preset="tiny", scenes=["box"], lens=spec, boards=0, samples=1, progress=False)
    assert jdr.read_image(tmp_path / "data" / "box" / "fisheye" / "0001.png").shape == (120, 160, 3)
    settings = json.loads((tmp_path / "data" / "manifest.json").read_text())["settings"]
    assert (settings["size"], settings["height"]) == (160, 120)
