"""Calibration a user can trust: odd x odd boards, the quality gate, EXIF rotations, the trust figures.

On real (tiny) Blender renders: a board with no orientation mark, and chessboard
"photos" made from rendered boards the ways a user's folder goes wrong (another
camera's zoom mixed in, a camera's EXIF rotation).
"""

import json
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from datagen.calibrate import FisheyeFit, canonical_order, preferred_fit
from datagen.manifest import identity as _identity
from jdr.cli import main


def test_canonical_order_starts_an_odd_by_odd_board_at_its_top():
    grid = np.stack(np.meshgrid(np.arange(7) * 10.0 + 50, np.arange(5) * 10.0 + 40), axis=-1).reshape(-1, 2)
    assert np.array_equal(canonical_order(grid[::-1], (7, 5)), grid)
    assert np.array_equal(canonical_order(grid, (7, 5)), grid)
    # a 9 x 6 board carries its orientation in its colours: left as found
    even = np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), axis=-1).reshape(-1, 2)
    assert np.array_equal(canonical_order(even[::-1], (9, 6)), even[::-1])


def test_of_plausible_restarts_the_fit_with_more_boards_wins_over_a_lower_rms():
    # the default preset's board seed 104 at 64 spp, sRGB corners: starts from 120/150 deg kept 39 of 40
    # boards at 0.1242 px (map 0.045 px from the exact one), from 240 deg 26 at 0.1210 px (map 0.103 px)
    def fit(kept, rms):
        used = np.arange(40) < kept
        return FisheyeFit(np.eye(3), np.zeros(4), rms, np.where(used, rms, 0.5), used, [], [])

    few, many, many_worse = fit(26, 0.1210), fit(39, 0.1242), fit(39, 0.1300)
    assert preferred_fit([few, many_worse, many]) is many
    assert preferred_fit([fit(34, 0.1226), few]).used.sum() == 34


def test_the_default_board_leaves_a_dataset_identity_as_it_was():
    settings = dict(scenes=["box"], frames=1, boards=4, size=256, fov_deg=180.0, focal_mm=16.0, sensor_mm=36.0,
                    samples=4, board_samples=4, denoise=False, seed=0, square_m=0.03)
    assert "board_squares" not in _identity(dict(settings, board_squares=[10, 7]))
    assert _identity(dict(settings, board_squares=[8, 6]))["board_squares"] == [8, 6]


def test_the_consensus_stops_after_ransac_s_number_of_trials():
    """Hartley and Zisserman, Multiple View Geometry (2nd ed.), Table 4.3: samples of 6 for p = 0.99 with 20, 30,
    40 and 50 % outliers need 16, 37, 97 and 293 trials; a clean set stops at the floor, a bad one at the cap."""
    from datagen.calibrate import CONSENSUS_MIN_TRIALS, _trials_needed

    assert [_trials_needed(kept, 6, 1000) for kept in (0.8, 0.7, 0.6, 0.5)] == [16, 37, 97, 293]
    assert _trials_needed(1.0, 6, 40) == _trials_needed(0.95, 6, 40) == CONSENSUS_MIN_TRIALS == 8
    assert _trials_needed(0.5, 6, 40) == 40


def test_an_odd_by_odd_board_calibrates_to_the_true_lens(tmp_path, capsys):
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    root = tmp_path / "odd"
    assert main(["render", "--out", str(root), "--preset", "tiny", "--scenes", "box", "--boards", "24",
                 "--board", "7x5", "--board-samples", "16", "--no-linear", "--quiet"]) == 0
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["identity"]["board_squares"] == [8, 6]
    assert main(["calibrate", str(root), "--plot", str(tmp_path / "trust.png")]) == 0
    printed = capsys.readouterr().out
    assert "predicted map error" in printed
    picture = cv2.imread(str(tmp_path / "trust.png"))
    assert picture is not None and picture.shape[1] > 800 and picture.std() > 10  # a drawn figure, not blank
    with h5py.File(root / "calibration.h5") as handle:
        K = handle["calibrated/K"][()]
        corners = handle["calibration/corners"][()]
        cal = dict(handle["calibration"].attrs)
        trust = dict(handle["uncertainty"].attrs)
        std = handle["uncertainty/map_std_px"][()]
        status = [s.decode() for s in handle["calibration/status"][()]]
    assert corners.shape == (24, 35, 2) and cal["boards_found"] >= 20 and cal["quality"] == "ok"
    assert status.count("used") == cal["boards_used"]
    f_true = 256 / np.pi  # the equidistant 180 deg lens across 256 px
    assert abs(K[0, 0] - f_true) < 0.5 and abs(K[1, 1] - f_true) < 0.5
    assert abs(K[0, 2] - 127.5) < 0.5 and abs(K[1, 2] - 127.5) < 0.5
    found = corners[~np.isnan(corners).any(axis=(1, 2))]
    assert (found[:, 0, 1] <= found[:, -1, 1]).all()  # one corner order on every board
    # the default for a render: linear-light corners (measured here: 0.016 px, the prediction 6x pessimistic)
    assert std.shape == (256, 256) and np.isfinite(std).sum() > 0.5 * std.size
    assert cal["corner_values"] == "linear"
    assert cal["map_rms_px"] < 2.0 * trust["expected_map_error_px"]
    # sRGB corners on the same boards: the uncertainty map against the error the map has (measured here:
    # 0.153 predicted, 0.123 px measured), and a file without the corner rule's attribute, as jdr 0.1 wrote it
    assert main(["calibrate", str(root), "--corners", "srgb", "--quiet"]) == 0
    with h5py.File(root / "calibration.h5") as handle:
        srgb = dict(handle["calibration"].attrs)
        srgb_trust = dict(handle["uncertainty"].attrs)
    assert "corner_values" not in srgb
    assert 0.5 < srgb["map_rms_px"] / srgb_trust["expected_map_error_px"] < 2.0
    assert cal["map_rms_px"] < 0.5 * srgb["map_rms_px"]
    assert trust["coverage"] > 0.8 and trust["cross_validation_px"] > 0


def _zoomed(image, zoom):
    """A digital zoom about the frame centre: another camera's lens, the same frame."""
    h, w = image.shape[:2]
    M = np.array([[zoom, 0, (1 - zoom) * (w - 1) / 2], [0, zoom, (1 - zoom) * (h - 1) / 2]])
    return cv2.warpAffine(image, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _photos(boards) -> list[Path]:
    return sorted((boards / "photos").glob("IMG_0*.jpg"))


def _calibrate(folder, out, *extra):
    return main(["calibrate", "--quiet", "--images", str(folder), "--board", "9x6", "--square", "0.03",
                 "--out", str(out), *extra])


@pytest.fixture(scope="module")
def plain_h5(boards, tmp_path_factory) -> Path:
    """The calibration of the boards' photos as they are, made once (the tests that change them compare with it)."""
    out = tmp_path_factory.mktemp("plain") / "plain.h5"
    assert _calibrate(boards / "photos", out) == 0
    return out


def test_a_few_bad_photos_are_dropped_and_named(boards, tmp_path, capsys):
    folder = tmp_path / "mostly_good"
    folder.mkdir()
    photos = _photos(boards)
    for path in photos:
        (folder / path.name).write_bytes(path.read_bytes())
    for path in photos[:4]:  # photos from a zoomed camera slipped in
        cv2.imwrite(str(folder / f"ZOOM_{path.stem}.png"), _zoomed(cv2.imread(str(path)), 1.5))
    assert _calibrate(folder, tmp_path / "c.h5") == 0
    printed = capsys.readouterr().out
    zoom_lines = [line for line in printed.splitlines() if line.startswith("ZOOM_") and "no board" not in line]
    assert len(zoom_lines) >= 2 and all("dropped as an outlier" in line for line in zoom_lines), zoom_lines
    with h5py.File(tmp_path / "c.h5") as handle:
        names = [f.decode() for f in handle["calibration/files"][()]]
        status = dict(zip(names, (s.decode() for s in handle["calibration/status"][()])))
        assert handle["calibration"].attrs["quality"] == "ok"
    assert {status[n] for n in names if n.startswith("ZOOM_")} <= {"outlier", "not found"}


def test_an_implausible_calibration_is_refused_unless_forced(boards, tmp_path, capsys):
    folder = tmp_path / "crops"
    folder.mkdir()
    photos = _photos(boards)[:10]  # 10 of the 16 (a fifth of the time of all: too few for the consensus trials)
    for k, path in enumerate(photos):  # every photo cropped elsewhere: no two agree on the lens's centre
        angle = 6 * np.pi * k / len(photos)
        shift = np.array([[1.0, 0, 12 * np.cos(angle)], [0, 1.0, 12 * np.sin(angle)]])
        cv2.imwrite(str(folder / f"{path.stem}.png"), cv2.warpAffine(cv2.imread(str(path)), shift, (320, 240),
                                                                     borderMode=cv2.BORDER_REPLICATE))
    out = tmp_path / "z.h5"
    out_before = tmp_path / "kept.h5"
    out_before.write_bytes(b"earlier work")
    assert _calibrate(folder, out_before) == 2
    err = capsys.readouterr().err
    assert "implausible calibration" in err and "disagree on the lens" in err and "--force" in err, err
    assert len(err.strip().splitlines()) == 1 and out_before.read_bytes() == b"earlier work"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crops", "kept.h5"]  # nothing else written, no leftovers
    assert _calibrate(folder, out, "--force", "--yaml", str(tmp_path / "z.yaml")) == 0
    assert "written with --force" in capsys.readouterr().err
    with h5py.File(out) as handle:
        assert handle["calibration"].attrs["quality"].startswith("forced: ")
    yaml_text = (tmp_path / "z.yaml").read_text()  # the YAML says so too, in a key and in its comment
    assert "FORCED past the quality gate" in yaml_text
    stored = cv2.FileStorage(str(tmp_path / "z.yaml"), cv2.FILE_STORAGE_READ)
    assert stored.getNode("jdr_quality").string().startswith("forced: ")
    assert stored.getNode("camera_matrix").mat().shape == (3, 3)  # still a file OpenCV and jdr read
    from jdr.cameras import read_calibration

    assert read_calibration(tmp_path / "z.yaml").width == 320


def test_an_exif_rotation_is_ignored_and_said(boards, tmp_path, capsys):
    from PIL import Image

    plain, tagged = tmp_path / "plain", tmp_path / "tagged"
    plain.mkdir()
    tagged.mkdir()
    for k, path in enumerate(_photos(boards)):
        (plain / path.name).write_bytes(path.read_bytes())
        with Image.open(path) as image:
            exif = image.getexif()
            if k % 3 == 0:
                exif[0x0112] = 6  # "rotate 90 deg to view": a camera held upright
            image.save(tagged / path.name, exif=exif, quality=95)
    for folder in (plain, tagged):  # the tagged photos were re-encoded: compare like with like
        if folder is plain:
            for path in plain.iterdir():
                with Image.open(path) as image:
                    image.save(path, quality=95)
    assert _calibrate(plain, tmp_path / "p.h5") == 0
    assert _calibrate(tagged, tmp_path / "t.h5") == 0
    printed = capsys.readouterr().out
    assert printed.count("EXIF rotation ignored") == len(range(0, len(_photos(boards)), 3))
    with h5py.File(tmp_path / "p.h5") as a, h5py.File(tmp_path / "t.h5") as b:
        np.testing.assert_allclose(a["calibrated/K"][()], b["calibrated/K"][()], atol=1e-9)
        assert b["calibration"].attrs["exif_rotation_ignored"]


@pytest.mark.parametrize("style", ["names-the-board", "assertion"])
def test_a_board_whose_pose_opencv_cannot_initialise_is_left_out_and_named(boards, plain_h5, tmp_path, capsys,
                                                                           monkeypatch, style):
    """OpenCV 5 names the board ("Cannot compute the initial pose for input array N"); OpenCV 4 fails an assertion
    that names none, and the board reaching farthest from the centre goes. Either way one board no longer sinks
    the calibration: the rest calibrate to the lens they give without it."""
    with h5py.File(plain_h5) as plain:
        found = [c for c in plain["calibration/corners"][()] if np.isfinite(c).all()]
    reach = [np.hypot(c[:, 0] - 159.5, c[:, 1] - 119.5).max() for c in found]
    culprit = found[int(np.argmax(reach))].reshape(-1, 1, 2)  # the rim board: the one reaching farthest out
    calibrate = cv2.fisheye.calibrate

    def failing(objects, images, *args, **kwargs):
        inside = [k for k, i in enumerate(images) if i.shape == culprit.shape and np.allclose(i, culprit)]
        if inside:
            raise cv2.error(f"OpenCV(5.1.0) fisheye.cpp:1018: error: (-5:Bad argument) Cannot compute the initial "
                            f"pose for input array {inside[0]}: the view is degenerate in function "
                            "'CalibrateExtrinsics'" if style == "names-the-board" else
                            "OpenCV(4.10.0) matrix.cpp:808: error: (-215:Assertion failed) 0 <= _rowRange.start && "
                            "_rowRange.start <= _rowRange.end in function 'Mat'")
        return calibrate(objects, images, *args, **kwargs)

    monkeypatch.setattr(cv2.fisheye, "calibrate", failing)
    assert _calibrate(boards / "photos", tmp_path / "rim.h5") == 0
    printed = capsys.readouterr().out
    left_out = [line for line in printed.splitlines() if "cannot initialise its pose" in line]
    assert len(left_out) == 1, printed
    with h5py.File(tmp_path / "rim.h5") as rim, h5py.File(plain_h5) as plain:
        status = [s.decode() for s in rim["calibration/status"][()]]
        assert status.count("unposed") == 1 and rim["calibration"].attrs["quality"] == "ok"
        assert status.count("used") >= plain["calibration/status"][()].tolist().count(b"used") - 1
    from jdr.maps import read_map

    k_rim, k_plain = (np.asarray(read_map(f, kind="calibrated").K) for f in (tmp_path / "rim.h5", plain_h5))
    np.testing.assert_allclose(k_rim, k_plain, rtol=0.01)  # one board fewer, the same lens


def _copied(boards, folder: Path, change=lambda k, image: image, keep=lambda k, path: True) -> Path:
    folder.mkdir()
    for k, path in enumerate(_photos(boards)):
        if keep(k, path):
            cv2.imwrite(str(folder / path.name), change(k, cv2.imread(str(path))))
    return folder


@pytest.mark.parametrize("order", ["alternate", "in order"])
def test_two_cameras_mixed_are_refused_however_the_photos_are_named(boards, tmp_path, capsys, order):
    """Half the photos from a camera zoomed 1.1x: taken in turn (IMG_0001 one camera, IMG_0002 the other) or one
    camera's folder after the other's. Before, only the first was refused; the second calibrated as a lens neither
    camera has (fx 118.9 against 113.0) and was written as ok."""
    other = (lambda k: k % 2 == 1) if order == "alternate" else (lambda k: k < 8)
    folder = _copied(boards, tmp_path / "mixed", lambda k, image: _zoomed(image, 1.1) if other(k) else image)
    assert _calibrate(folder, tmp_path / "mixed.h5") == 2
    err = capsys.readouterr().err
    assert "the photos disagree on the lens" in err and len(err.strip().splitlines()) == 1, err
    assert ("the first and the second half by name" in err) == (order == "in order")
    assert not (tmp_path / "mixed.h5").exists()


def test_boards_only_in_the_centre_calibrate_and_say_where_the_map_is_extrapolated(boards, plain_h5, tmp_path,
                                                                                  capsys):
    """A user's set often has no board near the rim: the 9 photos whose corners stay within 110 px of the centre
    (of a 320 x 240 frame whose boards reach 147 px) pass the gate, with the lens of the full set."""
    with h5py.File(plain_h5) as handle:
        corners = handle["calibration/corners"][()]
        files = [f.decode() for f in handle["calibration/files"][()]]
    reach = {f: np.hypot(c[:, 0] - 159.5, c[:, 1] - 119.5).max() for f, c in zip(files, corners)
             if np.isfinite(c).all()}
    central = {f for f, r in reach.items() if r < 110}
    assert 8 <= len(central) <= 10 and max(reach.values()) > 140
    folder = _copied(boards, tmp_path / "centre", keep=lambda k, path: path.name in central)
    assert main(["calibrate", "--images", str(folder), "--board", "9x6", "--square", "0.03",
                 "--out", str(tmp_path / "centre.h5")]) == 0
    printed = capsys.readouterr().out
    assert "outer third" in printed
    with h5py.File(tmp_path / "centre.h5") as centre, h5py.File(plain_h5) as full:
        assert centre["calibration"].attrs["quality"] == "ok"
        np.testing.assert_allclose(centre["calibrated/K"][()], full["calibrated/K"][()], atol=0.5)
        halves = centre["uncertainty"].attrs  # the halves, few boards each, agree as well as their fits predict
        assert halves["halves_common_px"] < 3.0 * halves["halves_predicted_px"]


def test_mirrored_photos_of_a_centred_lens_give_that_lens(boards, plain_h5, tmp_path):
    """Every other photo flipped left-right: about a lens centred in the frame (the suite's is within 0.2 px) a
    mirrored photo is the photo of a mirrored board through the same lens, so the right answer is that lens
    (the gate has nothing to refuse), not a refusal."""
    folder = _copied(boards, tmp_path / "mirrored", lambda k, image: cv2.flip(image, 1) if k % 2 else image)
    assert _calibrate(folder, tmp_path / "mirrored.h5") == 0
    with h5py.File(tmp_path / "mirrored.h5") as mirrored, h5py.File(plain_h5) as plain:
        np.testing.assert_allclose(mirrored["calibrated/K"][()], plain["calibrated/K"][()], atol=0.5)


def test_a_board_rendered_at_the_rim_is_left_out_and_the_rest_calibrate_to_the_exact_map(tmp_path, capsys):
    """Seed 283's 16th board reaches 90.6 deg off the axis (the corners' largest angle, from the seeded poses;
    `jdr render --preset paper --boards 150 --seed 41`'s board 150, which sank that calibration, reaches 90.8):
    OpenCV cannot initialise its pose, so it is left out and named, and the other boards give the exact lens's map
    (measured: 0.10 px RMS against 0.08 predicted, 13 boards at 256 px; the seed-41 set: 0.011 px)."""
    pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")
    root = tmp_path / "rim"
    assert main(["render", "--out", str(root), "--preset", "tiny", "--scenes", "box", "--boards", "16", "--seed",
                 "283", "--board-samples", "64", "--quiet"]) == 0
    assert main(["calibrate", str(root)]) == 0
    printed = capsys.readouterr().out
    assert "0016.png" in printed and "cannot initialise its pose" in printed, printed
    with h5py.File(root / "calibration.h5") as handle:
        status = dict(zip((f.decode() for f in handle["calibration/files"][()]),
                          (s.decode() for s in handle["calibration/status"][()])))
        cal, trust = dict(handle["calibration"].attrs), dict(handle["uncertainty"].attrs)
    assert status["0016.png"] == "unposed" and list(status.values()).count("used") >= 12
    assert cal["quality"] == "ok"
    assert cal["map_rms_px"] < min(0.15, 2.0 * trust["expected_map_error_px"])


def test_a_less_sure_fit_is_written_with_a_warning_and_a_useless_one_refused(boards, tmp_path, capsys):
    """The predicted map error above what a rectification needs (here a 0.1 px need, against the set's 0.2 px) is a
    warning naming the remedy: the fit is plausible, only less sure (a set of 12 real photos predicted 1.12 px and
    was refused at the 1 px need); above the refusal limit nothing is written."""
    from datagen.calibrate import QualityLimits, calibrate_images

    folder = boards / "photos"
    result = calibrate_images(folder, board=(9, 6), square=0.03, out=tmp_path / "a.h5", progress=False,
                              limits=QualityLimits(max_map_error_px=0.1, refuse_map_error_px=1.0))
    assert result.quality == "ok" and 0.1 < result.trust.expected_px < 1.0
    warned = result.trust.warnings(QualityLimits(max_map_error_px=0.1))
    assert any("predicted map error" in w and "add photos" in w for w in warned), warned
    assert not any("predicted map error" in w for w in result.trust.warnings())  # the 1 px need: no warning
    from jdr.errors import JdrInputError

    with pytest.raises(JdrInputError, match="predicted map error .* > 0.1 px"):
        calibrate_images(folder, board=(9, 6), square=0.03, out=tmp_path / "b.h5", progress=False,
                         limits=QualityLimits(max_map_error_px=0.05, refuse_map_error_px=0.1))
    assert not (tmp_path / "b.h5").exists()


@pytest.mark.parametrize("misdetected", [3, 10])
def test_misdetected_boards_are_dropped_and_named_and_a_majority_refused(boards, plain_h5, tmp_path, capsys,
                                                                        monkeypatch, misdetected):
    """A misdetected grid: two of its rows swapped (the corners in an order no rigid board gives). A few are
    dropped as outliers and named, the rest calibrate to the lens of the clean photos; most of the boards so
    wrong leave no lens to trust, and the calibration is refused, nothing written."""
    import datagen.calibrate as calibrate

    real = calibrate._photo_corners
    names = []

    def misread(files, board, *args, **kwargs):
        corners = real(files, board, *args, **kwargs)
        cols = board[0]
        found = [k for k in range(len(files)) if np.isfinite(corners[k]).all()]
        for k in found[:misdetected]:
            grid = corners[k].reshape(-1, cols, 2).copy()
            grid[[1, 3]] = grid[[3, 1]]
            corners[k] = grid.reshape(-1, 2)
            names.append(files[k].name)
        return corners

    monkeypatch.setattr(calibrate, "_photo_corners", misread)
    out = tmp_path / "m.h5"
    code = _calibrate(boards / "photos", out)
    captured = capsys.readouterr()
    if misdetected == 3:
        assert code == 0, captured.err
        dropped = [line.split(":")[0] for line in captured.out.splitlines() if "dropped as an outlier" in line]
        assert set(names) <= set(dropped), (names, captured.out)
        from jdr.maps import read_map

        k_misread, k_plain = (np.asarray(read_map(f, kind="calibrated").K) for f in (tmp_path / "m.h5", plain_h5))
        np.testing.assert_allclose(k_misread, k_plain, rtol=0.01)
    else:
        assert code == 2 and not out.exists()
        assert len(captured.err.strip().splitlines()) == 1 and "--force" in captured.err, captured.err
