"""Lens models: round trips, closed forms, OpenCV as the external reference, calibration files."""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from jdr.cameras import (
    BlenderPolynomial,
    Equidistant,
    EquidistantFisheye,
    Equisolid,
    KannalaBrandt,
    Orthographic,
    Pinhole,
    Scaramuzza,
    Stereographic,
    fit_blender_polynomial,
    lens_from_dict,
    parse_lens,
    parse_size,
    read_calibration,
    write_opencv_yaml,
)
from jdr.errors import JdrInputError
from jdr.maps import analytic_map, lens_map, opencv_map, read_map, write_map

W, H = 640, 480
KB_K = [[201.5, 0.0, 321.3], [0.0, 202.25, 236.8], [0.0, 0.0, 1.0]]
KB_D = [0.021, -0.012, 0.0031, -0.0006]


def _ocam_lens(width=W, height=H, *, invpol=True):
    """An OCamCalib-style lens with an invpol fitted the way OCamCalib's findinvpoly does (least squares)."""
    pol = [-185.0, 0.0, 2.4e-3, -3.1e-6, 1.2e-8]
    lens = Scaramuzza(pol, None, (height - 1) / 2 + 3.2, (width - 1) / 2 - 2.1, 1.0004, -2e-4, 3e-4, width, height)
    if not invpol:
        return lens
    rho = np.linspace(0, lens._rho_max, 2000)
    elevation = np.arctan2(np.polyval(pol[::-1], rho), rho)  # world2cam's theta = atan(z / |xy|)
    coefficients = np.polynomial.polynomial.polyfit(elevation, rho, 12)
    return Scaramuzza(pol, coefficients, lens.xc, lens.yc, lens.c, lens.d, lens.e, width, height)


LENSES = {
    "equidistant": lambda: Equidistant(W, H, 180),
    "equisolid": lambda: Equisolid(W, H, 200),
    "stereographic": lambda: Stereographic(W, H, 180),
    "orthographic": lambda: Orthographic(W, H, 170),
    "kannala_brandt": lambda: KannalaBrandt(KB_K, KB_D, W, H),
    "scaramuzza": _ocam_lens,
    "blender_polynomial": lambda: BlenderPolynomial([-1e-5, -0.0852, 1e-5, -2e-6, 1e-8], W, H, fov_deg=190),
}


def _off_axis(rays):
    return np.arctan2(np.hypot(rays[..., 0], rays[..., 1]), rays[..., 2])


@pytest.mark.parametrize("name", LENSES)
def test_round_trip_pixels_rays_pixels(name):
    lens = LENSES[name]()
    rng = np.random.default_rng(1)
    px, py = rng.uniform(0, W - 1, 4000), rng.uniform(0, H - 1, 4000)
    rays = lens.unproject(px, py)
    assert np.allclose(np.linalg.norm(rays, axis=-1), 1.0)
    imaged = _off_axis(rays) < lens.max_theta - 1e-9
    assert imaged.mean() > 0.8
    qx, qy = lens.project(rays[imaged])
    assert np.max(np.hypot(qx - px[imaged], qy - py[imaged])) < 1e-8


@pytest.mark.parametrize("name", LENSES)
def test_round_trip_rays_pixels_rays(name):
    lens = LENSES[name]()
    rng = np.random.default_rng(2)
    theta = rng.uniform(0, lens.max_theta * 0.999, 3000)
    phi = rng.uniform(-np.pi, np.pi, theta.size)
    rays = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    back = lens.unproject(*lens.project(rays))
    assert np.max(np.linalg.norm(back - rays, axis=-1)) < 1e-9


@pytest.mark.parametrize("cls, g", [(Equidistant, lambda t: t), (Equisolid, lambda t: 2 * math.sin(t / 2)),
                                    (Stereographic, lambda t: 2 * math.tan(t / 2)), (Orthographic, math.sin)])
def test_classical_models_match_their_closed_forms(cls, g):
    fov = 160.0
    lens = cls(W, H, fov)
    f = (W / 2) / g(math.radians(fov / 2))
    assert lens.focal_px == pytest.approx(f)
    for theta_deg, phi_deg in [(0, 0), (10, 30), (45, -120), (79.9, 200)]:
        theta, phi = math.radians(theta_deg), math.radians(phi_deg)
        ray = [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
        x, y = lens.project(np.array(ray))
        r = f * g(theta)
        assert float(x) == pytest.approx((W - 1) / 2 + r * math.cos(phi), abs=1e-9)
        assert float(y) == pytest.approx((H - 1) / 2 + r * math.sin(phi), abs=1e-9)
    # the image circle of the fov just fills the width
    x, _ = lens.project(np.array([math.sin(math.radians(fov / 2)), 0, math.cos(math.radians(fov / 2))]))
    assert float(x) == pytest.approx((W - 1) / 2 + W / 2)


def test_equidistant_keeps_the_square_convention():
    assert EquidistantFisheye(512, 180).focal_px == pytest.approx(162.97, abs=0.01)
    assert Equidistant(512, 512, 180) == EquidistantFisheye(512, 180)
    assert Pinhole(640, height=480).centre == (319.5, 239.5)
    assert Pinhole(640, height=480).focal_px == pytest.approx(16 / 36 * 640)


def test_rays_beyond_the_field_of_view_are_not_imaged():
    lens = Equisolid(W, H, 90)  # the 16 mm target's corners are 53 deg off-axis
    x, y = lens.project(np.array([[math.sin(0.9), 0, math.cos(0.9)], [0, 0, 1.0]]))
    assert np.isnan(x[0]) and np.isnan(y[0]) and np.isfinite(x[1])
    rmap = lens_map(lens)
    outside = ~rmap.mask()
    assert outside.any() and np.all(rmap.map_x[(rmap.map_x < 0)] == -1)


def test_kannala_brandt_matches_opencv_projection_and_map():
    lens = KannalaBrandt(KB_K, KB_D, W, H)
    rng = np.random.default_rng(3)
    points = rng.normal(size=(500, 3))
    points[:, 2] = np.abs(points[:, 2]) + 0.2
    expected, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), np.array(KB_K),
                                            np.array(KB_D))
    x, y = lens.project(points)
    assert np.max(np.abs(np.stack([x, y], -1) - expected.reshape(-1, 2))) < 1e-9
    skewed = np.array(KB_K)
    skewed[0, 1] = 0.01 * skewed[0, 0]
    expected, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), skewed,
                                            np.array(KB_D), alpha=0.01)
    x, y = KannalaBrandt(skewed, KB_D, W, H).project(points)
    assert np.max(np.abs(np.stack([x, y], -1) - expected.reshape(-1, 2))) < 1e-9
    # OpenCV's own undistortion map, for the non-square frame and the 16 mm target
    cv_x, cv_y = opencv_map(KB_K, KB_D, (W, H))
    ours = lens_map(lens)
    assert np.max(np.abs(ours.map_x - cv_x)) < 2e-3 and np.max(np.abs(ours.map_y - cv_y)) < 2e-3
    pixels = np.array([[200.0, 150.0], [320.0, 240.0], [450.0, 330.0], [150.0, 400.0]])  # < 90 deg off-axis
    undistorted = cv2.fisheye.undistortPoints(pixels.reshape(-1, 1, 2), np.array(KB_K), np.array(KB_D),
                                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    ray = lens.unproject(pixels[:, 0], pixels[:, 1])
    assert np.allclose(ray[:, :2] / ray[:, 2:], undistorted.reshape(-1, 2), atol=1e-6)


def test_kannala_brandt_with_zero_distortion_is_equidistant():
    eq = Equidistant(W, H, 190)
    cx, cy = eq.centre
    kb = KannalaBrandt([[eq.focal_px, 0, cx], [0, eq.focal_px, cy], [0, 0, 1]], np.zeros(4), W, H)
    a, b = lens_map(eq), lens_map(kb)
    assert np.array_equal(a.map_x, b.map_x) and np.array_equal(a.map_y, b.map_y)


def test_scaramuzza_matches_ocamcalib_world2cam_and_cam2world():
    """The C functions of OCamCalib (ocam_functions.c), written out for four points."""
    lens = _ocam_lens()
    pol, invpol = lens.pol, lens.invpol
    for row, col in [(10.0, 20.0), (240.0, 320.0), (400.0, 600.0), (100.0, 500.0)]:
        invdet = 1 / (lens.c - lens.d * lens.e)
        xp = invdet * ((row - lens.xc) - lens.d * (col - lens.yc))
        yp = invdet * (-lens.e * (row - lens.xc) + lens.c * (col - lens.yc))
        zp = np.polyval(pol[::-1], math.hypot(xp, yp))
        point = np.array([xp, yp, zp]) / math.sqrt(xp * xp + yp * yp + zp * zp)  # cam2world, OCam frame
        ray = lens.unproject(col, row)
        assert np.allclose(ray, [point[1], point[0], -point[2]], atol=1e-12)
        norm = math.hypot(point[0], point[1])  # world2cam with invpol
        rho = np.polyval(invpol[::-1], math.atan(point[2] / norm))
        x, y = point[0] / norm * rho, point[1] / norm * rho
        ocam_row, ocam_col = x * lens.c + y * lens.d + lens.xc, x * lens.e + y + lens.yc
        px, py = lens.project(ray)
        assert float(px) == pytest.approx(ocam_col, abs=0.05) and float(py) == pytest.approx(ocam_row, abs=0.05)
        assert float(px) == pytest.approx(col, abs=1e-8) and float(py) == pytest.approx(row, abs=1e-8)
    # without invpol, projection inverts pol numerically to the same points
    plain = _ocam_lens(invpol=False)
    rays = lens.unproject(np.array([5.0, 333.0]), np.array([7.0, 222.0]))
    assert np.allclose(np.stack(plain.project(rays)), np.stack(lens.project(rays)), atol=1e-8)


def test_blender_polynomial_linear_term_is_the_equidistant_lens():
    fov = math.radians(180)
    poly = BlenderPolynomial([0, -fov / 36.0, 0, 0, 0], W, H, sensor_mm=36)
    eq = Equidistant(W, H, 180)
    a, b = lens_map(eq), lens_map(poly)
    assert np.max(np.abs(a.map_x - b.map_x)) < 1e-4 and np.max(np.abs(a.map_y - b.map_y)) < 1e-4
    assert poly.radius_px == pytest.approx(W / 2)
    assert np.array_equal(a.mask(), b.mask())


@pytest.mark.parametrize("lens, limit", [(Equidistant(W, H, 180), 1e-6), (Equisolid(W, H, 180), 0.5),
                                         (Stereographic(W, H, 180), 0.5), (LENSES["kannala_brandt"], 0.5)])
def test_blender_polynomial_fit(lens, limit):
    lens = lens() if callable(lens) else lens
    if isinstance(lens, KannalaBrandt):  # Blender's lens is centred with square pixels
        f = 260.0  # the corners 87 deg off-axis, short of where this D folds back (119 deg at f = 201.5)
        lens = KannalaBrandt([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]], lens.D, W, H)
    fitted, residual = fit_blender_polynomial(lens)
    assert residual < limit
    rng = np.random.default_rng(4)
    px, py = rng.uniform(0, W - 1, 500), rng.uniform(0, H - 1, 500)
    rays = lens.unproject(px, py)
    keep = _off_axis(rays) < fitted.max_theta - 1e-6
    qx, qy = fitted.project(rays[keep])
    assert np.max(np.hypot(qx - px[keep], qy - py[keep])) <= residual + 1e-6


def test_blender_fit_refuses_what_blender_cannot_be():
    with pytest.raises(JdrInputError, match="centred"):
        fit_blender_polynomial(KannalaBrandt(KB_K, KB_D, W, H))


def test_scaling_a_calibration_keeps_the_geometry():
    lens = KannalaBrandt(KB_K, KB_D, W, H)
    half = lens.scaled(W // 2, H // 2)
    # the same ray lands on the same spot of the frame, in the smaller pixels
    rays = lens.unproject(np.array([10.0, 400.0]), np.array([30.0, 300.0]))
    x, y = half.project(rays)
    assert np.allclose(x, (np.array([10.0, 400.0]) + 0.5) / 2 - 0.5)
    assert np.allclose(y, (np.array([30.0, 300.0]) + 0.5) / 2 - 0.5)
    ocam = _ocam_lens()
    x, y = ocam.scaled(2 * W, 2 * H).project(ocam.unproject(np.array([50.0]), np.array([60.0])))
    assert x[0] == pytest.approx(100.5) and y[0] == pytest.approx(120.5)
    with pytest.raises(JdrInputError, match="aspect ratio"):
        lens.scaled(640, 360)


@pytest.mark.parametrize("name", LENSES)
def test_lens_description_rebuilds_the_lens(name):
    lens = LENSES[name]()
    rebuilt = lens_from_dict(lens.to_dict())
    assert rebuilt == lens
    a, b = lens_map(lens), lens_map(rebuilt)
    assert np.array_equal(a.map_x, b.map_x)


# ------------------------------------------------------------------------------------------------
# files and the --lens grammar
# ------------------------------------------------------------------------------------------------

def _write_kalibr(path, K=KB_K, D=KB_D, size=(W, H)):
    path.write_text(f"""cam0:
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: {list(D)}
  distortion_model: equidistant
  intrinsics: [{K[0][0]}, {K[1][1]}, {K[0][2]}, {K[1][2]}]
  resolution: [{size[0]}, {size[1]}]
  rostopic: /cam0/image_raw
""")
    return path


def _write_ocam(path, lens):
    def line(values):
        return f"{len(values)} " + " ".join(f"{v:.10e}" for v in values)

    path.write_text(
        "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by "
        f"cam2world\n\n{line(lens.pol)}\n\n"
        "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used by "
        f"world2cam\n\n{line(lens.invpol)}\n\n"
        f"#center: \"row\" and \"column\", starting from 0 (C convention)\n\n{lens.xc:.10f} {lens.yc:.10f}\n\n"
        f"#affine parameters \"c\", \"d\", \"e\"\n\n{lens.c:.10f} {lens.d:.10f} {lens.e:.10f}\n\n"
        f"#image size: \"height\" and \"width\"\n\n{lens.height} {lens.width}\n")
    return path


def _write_ros(path):
    flat = [v for row in KB_K for v in row]
    path.write_text(f"image_width: {W}\nimage_height: {H}\ncamera_name: fisheye\ncamera_matrix:\n  rows: 3\n"
                    f"  cols: 3\n  data: {flat}\ndistortion_model: equidistant\ndistortion_coefficients:\n"
                    f"  rows: 1\n  cols: 4\n  data: {KB_D}\n")
    return path


def test_opencv_yaml_round_trip_through_cv2_filestorage(tmp_path):
    lens = KannalaBrandt(KB_K, KB_D, W, H)
    for name in ("calib.yaml", "calib.xml"):
        path = write_opencv_yaml(tmp_path / name, lens, rms=0.123)
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        assert np.array_equal(storage.getNode("camera_matrix").mat(), np.array(KB_K))
        assert np.array_equal(storage.getNode("distortion_coefficients").mat().ravel(), np.array(KB_D))
        assert int(storage.getNode("image_width").real()) == W and int(storage.getNode("image_height").real()) == H
        assert storage.getNode("avg_reprojection_error").real() == pytest.approx(0.123)
        storage.release()
        assert read_calibration(path) == lens
    assert [p.name for p in tmp_path.iterdir()] and not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize("kind", ["opencv_yaml", "opencv_xml", "kalibr", "ros"])
def test_map_from_each_kb_file_equals_the_map_from_the_numbers(tmp_path, kind):
    lens = KannalaBrandt(KB_K, KB_D, W, H)
    path = {"opencv_yaml": lambda: write_opencv_yaml(tmp_path / "c.yaml", lens),
            "opencv_xml": lambda: write_opencv_yaml(tmp_path / "c.xml", lens),
            "kalibr": lambda: _write_kalibr(tmp_path / "camchain.yaml"),
            "ros": lambda: _write_ros(tmp_path / "camera_info.yaml")}[kind]()
    from_file = lens_map(parse_lens(f"kb:{path}"))
    expected = lens_map(lens)
    assert np.array_equal(from_file.map_x, expected.map_x) and np.array_equal(from_file.map_y, expected.map_y)
    scaled = lens_map(parse_lens(f"kb:{path}", (320, 240)))
    assert np.array_equal(scaled.map_x, lens_map(lens.scaled(320, 240)).map_x)


def test_map_from_an_ocamcalib_file_equals_the_map_from_the_numbers(tmp_path):
    lens = _ocam_lens()
    path = _write_ocam(tmp_path / "calib_results.txt", lens)
    from_file = lens_map(parse_lens(f"ocam:{path}"))
    expected = lens_map(lens)
    assert np.max(np.abs(from_file.map_x - expected.map_x)) < 1e-6
    assert np.max(np.abs(from_file.map_y - expected.map_y)) < 1e-6


def test_lens_grammar():
    assert parse_size("640x480") == (640, 480) and parse_size("512") == (512, 512)
    assert parse_lens("equisolid", (640, 480), fov_deg=200) == Equisolid(640, 480, 200)
    assert parse_lens("stereographic", (64, 48)).fov_deg == 180
    poly = parse_lens("polynomial:0,-0.05,0,0,0", (64, 48), fov_deg=120)
    assert isinstance(poly, BlenderPolynomial) and poly.fov_deg == 120


def test_map_file_records_the_lens(tmp_path):
    lens = Stereographic(W, H, 190)
    rmap = lens_map(lens, focal_mm=3.0)  # a target wide enough to reach past H / 2
    write_map(tmp_path / "m.h5", rmap)
    back = read_map(tmp_path / "m.h5")
    assert lens_from_dict(back.lens) == lens
    assert back.sensor_shape == (H, W) and back.radius_px == W / 2 and back.centre == lens.centre
    assert np.array_equal(back.mask(), rmap.mask())
    # the 4:3 frame's circle is W / 2 wide, not the inscribed min(W, H) / 2
    assert rmap.mask().sum() > np.count_nonzero(
        np.hypot(rmap.map_x - lens.centre[0], rmap.map_y - lens.centre[1]) <= H / 2)


def test_analytic_map_is_the_equidistant_lens_map():
    a = analytic_map(128, 160)
    b = lens_map(Equidistant(128, 128, 160))
    assert np.array_equal(a[0], b.map_x) and np.array_equal(a[1], b.map_y)


@pytest.mark.parametrize("spec, size, fov, message", [
    ("fisheye", (64, 48), None, "unknown lens"),
    ("orthographic", (64, 48), 181, r"\(0, 180\]"),
    ("stereographic", (64, 48), 360, r"\(0, 360\)"),
    ("equidistant", None, None, "needs a frame size"),
    ("polynomial:0,-0.05", (64, 48), None, "want 5 coefficients"),
    ("polynomial:0,0.05,0,0,0", (64, 48), None, "sign"),
    ("polynomial:0,-0.1,0.01,0,0", (64, 48), None, "not monotone"),
    ("polynomial:0,-0.05,a,0,0", (64, 48), None, "must be numbers"),
])
def test_bad_lens_specs(spec, size, fov, message):
    with pytest.raises(JdrInputError, match=message):
        parse_lens(spec, size, fov_deg=fov)


def test_bad_calibration_files(tmp_path):
    def refused(text, message, name="c.yaml", spec="kb"):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(JdrInputError, match=message) as info:
            parse_lens(f"{spec}:{path}")
        assert str(path) in str(info.value)

    refused("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n", "no 'camera_matrix'")
    refused("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
            "   cols: 3\n   dt: d\n   data: [ 200., 0., 320., 0., 200., 240., 0., 0., 1. ]\n"
            "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
            "   data: [ 0.1, 0.01, 0., 0., 0. ]\n", "pinhole radial-tangential")
    refused("cam0:\n  camera_model: omni\n  distortion_model: radtan\n  intrinsics: [1, 2, 3, 4, 5]\n"
            "  distortion_coeffs: [0, 0, 0, 0]\n  resolution: [640, 480]\n", "jdr reads pinhole-equidistant")
    refused("cam0:\n  camera_model: pinhole\n  distortion_model: equidistant\n  intrinsics: [1, 2, 3, 4]\n",
            "has no 'distortion_coeffs'")
    refused("just: [a, yaml, file]\n", "unknown calibration format")
    refused("{{{ not yaml", "not valid YAML")
    refused("hello world\n", "unknown calibration format", name="c.txt")
    refused("\x00\x01binary", "unknown calibration format|not a readable", name="c.bin")
    lens = _ocam_lens()
    path = _write_ocam(tmp_path / "calib_results.txt", lens)
    with pytest.raises(JdrInputError, match="holds an OCamCalib calibration; use 'ocam:"):
        parse_lens(f"kb:{path}")
    refused(path.read_text().replace("768", "x").replace(f"\n{H} {W}\n", "\n"), "5 data lines", name="short.txt",
            spec="ocam")
    with pytest.raises(JdrInputError, match="aspect ratio"):
        parse_lens(f"ocam:{path}", (640, 360))
    with pytest.raises(JdrInputError, match="--fov does not apply"):
        parse_lens(f"ocam:{path}", fov_deg=180)
    with pytest.raises(JdrInputError, match="no such calibration file"):
        parse_lens(f"kb:{tmp_path / 'missing.yaml'}")


def test_the_readme_map_commands_run_as_written_on_the_shipped_examples(tmp_path, monkeypatch):
    """Every ``jdr map`` line of the lens guide that reads a file from ``examples/`` (issue 24, item 5)."""
    import shlex

    from jdr.cli import main
    from jdr.maps import read_map

    repo = Path(__file__).resolve().parents[2]
    lines = [line.split("#")[0].strip() for line in (repo / "docs" / "guide" / "lenses.md").read_text().splitlines()
             if line.startswith("jdr map ") and "examples/" in line]
    assert len(lines) >= 3, lines
    (tmp_path / "examples").symlink_to(repo / "examples")
    monkeypatch.chdir(tmp_path)
    for line in lines:
        argv = shlex.split(line)[1:]
        assert main(argv) == 0, line
        out = tmp_path / argv[argv.index("--out") + 1]
        rmap = read_map(out)
        assert rmap.mask().mean() > 0.5, line
    assert read_map(tmp_path / "kb.h5").map_x.shape == (480, 640)
