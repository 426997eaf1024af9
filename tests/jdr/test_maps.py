import cv2
import h5py
import numpy as np
import pytest
import scipy.io

from jdr.cameras import EquidistantFisheye, Pinhole
from jdr.errors import JdrInputError
from jdr.maps import RectificationMap, analytic_map, check_map, opencv_map, read_map, valid_mask, write_map


def closed_form(size, fov_deg, focal_mm=16.0, sensor_mm=36.0):
    """SPEC section 2, written out independently of jdr.cameras."""
    c = (size - 1) / 2
    f_p = focal_mm / sensor_mm * size
    f_f = size / np.deg2rad(fov_deg)
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    rho = np.hypot(u - c, v - c)
    theta = np.arctan(rho / f_p)
    phi = np.arctan2(v - c, u - c)
    return c + f_f * theta * np.cos(phi), c + f_f * theta * np.sin(phi)


@pytest.mark.parametrize("size,fov", [(512, 180.0), (64, 180.0), (100, 160.0)])
def test_analytic_map_matches_closed_form(size, fov):
    map_x, map_y = analytic_map(size, fov)
    ref_x, ref_y = closed_form(size, fov)
    assert map_x.dtype == np.float32 and map_x.shape == (size, size)
    assert np.abs(map_x - ref_x).max() < 1e-3 and np.abs(map_y - ref_y).max() < 1e-3


def test_focal_lengths_of_spec():
    assert EquidistantFisheye(512, 180).focal_px == pytest.approx(162.97, abs=0.01)
    assert EquidistantFisheye(512, 160).focal_px == pytest.approx(183.35, abs=0.01)
    assert Pinhole(512).focal_px == pytest.approx(227.56, abs=0.01)
    assert Pinhole(512).fov_deg == pytest.approx(96.7, abs=0.05)


def test_camera_round_trip():
    cam = EquidistantFisheye(64, 180)
    x, y = np.meshgrid(np.linspace(5, 58, 7), np.linspace(3, 60, 7))
    inside = np.hypot(x - 31.5, y - 31.5) <= 32  # beyond the 180 deg circle the lens images nothing
    px, py = cam.project(cam.unproject(x, y))
    assert np.allclose(px[inside], x[inside]) and np.allclose(py[inside], y[inside])
    assert np.isnan(px[~inside]).all()


def test_analytic_map_reproduces_york(york_root):
    york = scipy.io.loadmat(york_root / "fov160to16mm512px.mat")
    map_x, map_y = analytic_map(512, 160)
    rms = np.sqrt(np.mean((map_x - york["mapx"]) ** 2 + (map_y - york["mapy"]) ** 2))
    assert rms < 0.08


def test_opencv_map_with_zero_distortion_is_the_equidistant_map():
    # OpenCV's fisheye model with D = 0 is r = f * theta: an external check of the geometry.
    size, fov = 128, 180.0
    f, c = size / np.pi, (size - 1) / 2
    K = np.array([[f, 0, c], [0, f, c], [0, 0, 1.0]])
    cv_x, cv_y = opencv_map(K, np.zeros(4), size)
    map_x, map_y = analytic_map(size, fov)
    assert np.abs(cv_x - map_x).max() < 1e-3 and np.abs(cv_y - map_y).max() < 1e-3


def test_valid_mask_image_circle():
    # A 16 mm pinhole at 96.7 deg stays inside a 180 deg circle...
    assert valid_mask(*analytic_map(64, 180)).all()
    # ...but not inside a 90 deg one: the corners fall outside the circle.
    mask = valid_mask(*analytic_map(64, 90))
    assert mask[32, 32] and not mask[0, 0] and 0.3 < mask.mean() < 0.95


def test_check_map_rejects_bad_maps():
    mx, my = analytic_map(32, 180)
    with pytest.raises(JdrInputError, match="differ in shape"):
        check_map(mx, my[:-1])
    bad = mx.copy()
    bad[3, 3] = np.nan
    with pytest.raises(JdrInputError, match="NaN"):
        check_map(bad, my)
    with pytest.raises(JdrInputError, match="outside"):
        check_map(mx + 40, my, (32, 32))
    check_map(mx, my, (32, 32))


@pytest.mark.parametrize("suffix", [".h5", ".mat"])
def test_map_round_trip(tmp_path, suffix):
    mx, my = analytic_map(48, 180)
    rmap = RectificationMap(mx, my, kind="analytic", fov_deg=180.0, focal_mm=16.0, sensor_mm=36.0)
    path = write_map(tmp_path / f"m{suffix}", rmap)
    back = read_map(path)
    assert np.array_equal(back.map_x, mx) and np.array_equal(back.map_y, my)
    if suffix == ".h5":
        assert back.kind == "analytic" and back.fov_deg == 180.0 and back.focal_mm == 16.0
        with h5py.File(path) as h:
            assert h.attrs["size"] == 48
    assert not list(tmp_path.glob(".*tmp*"))


def test_grouped_maps(tmp_path):
    mx, my = analytic_map(32, 180)
    K = np.eye(3)
    cal = RectificationMap(mx + 0.1, my, kind="calibrated", K=K, D=np.zeros(4))
    path = write_map(tmp_path / "calibration.h5", RectificationMap(mx, my, kind="analytic"), cal)
    assert read_map(path).kind == "calibrated"
    assert np.array_equal(read_map(path, kind="analytic").map_x, mx)
    assert np.array_equal(read_map(path, kind="calibrated").K, K)


def test_read_map_errors(tmp_path):
    with pytest.raises(JdrInputError, match="no such map file"):
        read_map(tmp_path / "missing.h5")
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(b"not hdf5 at all")
    with pytest.raises(JdrInputError, match="corrupt.h5: not a readable HDF5"):
        read_map(corrupt)
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    with pytest.raises(JdrInputError, match="holds no map"):
        read_map(tmp_path / "empty.h5")
    scipy.io.savemat(tmp_path / "other.mat", {"foo": np.zeros(3)})
    with pytest.raises(JdrInputError, match="lacks 'mapx'"):
        read_map(tmp_path / "other.mat")
    (tmp_path / "m.txt").write_text("x")
    with pytest.raises(JdrInputError, match="unknown map format"):
        read_map(tmp_path / "m.txt")


def test_remap_identity():
    from jdr.maps import remap

    img = np.random.default_rng(0).random((20, 24, 3)).astype(np.float32)
    v, u = np.mgrid[0:20, 0:24].astype(np.float32)
    assert np.allclose(remap(img, u, v), img, atol=1e-6)
    assert np.allclose(cv2.remap(img, u + 0.5, v, cv2.INTER_LINEAR)[:, :-1], remap(img, u + 0.5, v)[:, :-1])


def test_source_box_holds_every_location_its_margin_and_keeps_the_bayer_phase():
    from jdr.maps import source_box

    map_x = np.array([[10.5, 20.0], [np.nan, 3.2]], np.float32)
    map_y = np.array([[31.2, 30.0], [99.0, 50.7]], np.float32)
    rows, cols = source_box(map_x, map_y, (100, 100), margin=4)
    assert (rows, cols) == (slice(26, 56), slice(0, 25))  # y 30..50.7 (the NaN's 99 is dropped), x 3.2..20
    rows, cols = source_box(map_x + 1, map_y, (100, 100), margin=1)
    assert cols.start == 2 and rows.start == 28  # floor(4.2) - 1 = 3, down to even; 30 - 1 = 29 -> 28
    assert source_box(np.full((2, 2), np.nan), np.full((2, 2), np.nan), (8, 6), margin=2) == (slice(0, 8), slice(0, 6))
    assert source_box(map_x, map_y, (40, 100), margin=4)[0] == slice(26, 40)  # cut to the image


def test_source_part_cuts_the_image_at_aligned_origin_and_sides_and_moves_the_map_exactly():
    from jdr.maps import source_part

    image = np.arange(101 * 90, dtype=np.float32).reshape(101, 90)
    map_x = np.array([[10.25, 30.5]], np.float32)
    map_y = np.array([[41.0, 97.75]], np.float32)
    part, mx, my = source_part(image, map_x, map_y, margin=3, align=4)
    # rows from 41 - 3 down to a multiple of 4 (36) to the image's edge (an odd side is all it allows there),
    # columns from 4 to 35, widened to a multiple of 4: 4 .. 36
    assert part.shape == (65, 32) and part[0, 0] == image[36, 4]
    np.testing.assert_array_equal(cv2.remap(part, mx, my, cv2.INTER_LINEAR), cv2.remap(image, map_x, map_y,
                                                                                        cv2.INTER_LINEAR))
    assert mx.dtype == np.float32 and float(mx[0, 0]) == 6.25 and float(my[0, 1]) == 61.75
    nowhere = np.full((1, 2), np.nan, np.float32)
    assert source_part(image, nowhere, nowhere, margin=3)[0] is image
