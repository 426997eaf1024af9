"""The dataset generator on real (tiny) Blender renders: layout, manifest, geometry,
calibration, resume, shards and bad input."""

import json
import os

import cv2
import h5py
import numpy as np
import pytest

pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")

import jdr  # noqa: E402
from datagen.dataset import render_dataset  # noqa: E402
from datagen.manifest import load_manifest, plan  # noqa: E402
from jdr.cli import main  # noqa: E402
from jdr.datasets import PairedDataset  # noqa: E402
from jdr.files import sha256_file as sha256  # noqa: E402


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    render_dataset(root, preset="tiny", progress=False)
    assert main(["calibrate", str(root)]) == 0
    return root


def test_layout_and_manifest(tiny):
    for scene in ("box", "teddy"):
        for kind in ("fisheye", "perspective"):
            image = jdr.read_image(tiny / scene / kind / "0001.png")
            assert image.shape == (256, 256, 3) and image.std() > 0.02
    assert len(list((tiny / "chessboards").glob("*.png"))) == 12
    assert not list(tiny.rglob(".*.tmp*"))
    manifest = json.loads((tiny / "manifest.json").read_text())
    assert manifest["versions"]["bpy"].startswith("5.3")
    assert manifest["settings"]["size"] == 256 and manifest["settings"]["fov_deg"] == 180.0
    assert len(manifest["files"]) == 16
    for rel, entry in manifest["files"].items():
        assert sha256(tiny / rel) == entry["sha256"] and entry["seconds"] > 0
    board = manifest["files"]["chessboards/0001.png"]
    assert np.allclose(np.array(board["board_rotation"]) @ np.array(board["board_rotation"]).T, np.eye(3), atol=1e-9)
    # The fisheye corners outside the image circle are black, the pinhole has none.
    fisheye = jdr.read_image(tiny / "box" / "fisheye" / "0001.png")
    assert fisheye[:3, :3].max() < 0.01


@pytest.mark.parametrize("scene", ["box", "teddy"])
def test_render_geometry_matches_the_analytic_map(tiny, scene):
    """SPEC section 2: the fisheye render remapped onto the pinhole grid lines up with the pinhole render."""
    fisheye = jdr.read_image(tiny / scene / "fisheye" / "0001.png")
    pinhole = jdr.read_image(tiny / scene / "perspective" / "0001.png")
    map_x, map_y = jdr.maps.analytic_map(256, 180.0)
    remapped = np.clip(jdr.maps.remap(fisheye, map_x, map_y, interpolation="cubic"), 0, 1)

    def grey(a):
        return cv2.cvtColor(a.astype(np.float32), cv2.COLOR_RGB2GRAY).astype(np.float64)

    (dx, dy), response = cv2.phaseCorrelate(grey(remapped), grey(pinhole), cv2.createHanningWindow((256, 256),
                                                                                                   cv2.CV_64F))
    assert response > 0.5 and np.hypot(dx, dy) <= 0.1
    # Moving the principal point by half a pixel is clearly worse (SPEC: 3-7 dB).
    shifted = np.clip(jdr.maps.remap(fisheye, map_x + 0.5, map_y + 0.5, interpolation="cubic"), 0, 1)
    assert jdr.metrics.psnr(pinhole, remapped) > jdr.metrics.psnr(pinhole, shifted) + 0.5


def test_calibration_file(tiny):
    with h5py.File(tiny / "calibration.h5") as h:
        assert set(h) == {"analytic", "calibrated", "calibration", "uncertainty"}
        K = h["calibrated/K"][()]
        assert h["uncertainty/map_std_px"].shape == (256, 256) and h["calibration"].attrs["quality"] == "ok"
        assert K.shape == (3, 3) and h["calibrated/D"].shape == (4,)
        assert h["calibrated/map_x"].shape == (256, 256)
        assert h["calibration/corners"].shape == (12, 54, 2)
        attrs = dict(h["calibration"].attrs)
    # True focal length 256 / pi = 81.49 px, centre 127.5.
    assert abs(K[0, 0] - 256 / np.pi) < 1.0 and abs(K[0, 2] - 127.5) < 1.0
    assert attrs["boards_found"] >= 4 and attrs["map_rms_px"] < 1.5
    data = PairedDataset(tiny)
    assert data.scenes == ["box", "teddy"] and data.map.kind == "calibrated"
    assert PairedDataset(tiny, map_kind="analytic").map.kind == "analytic"
    pair = data.load("box", "0001")
    out = jdr.rectify(jdr.cfa.mosaic(pair.fisheye), pair.map.map_x, pair.map.map_y, method="bilinear")
    assert jdr.metrics.psnr(pair.pinhole, out) > 20


def test_rerun_skips_intact_views_and_redoes_damaged_ones(tiny):
    before = json.loads((tiny / "manifest.json").read_text())
    target = tiny / "teddy" / "fisheye" / "0001.png"
    target.write_bytes(b"damaged")
    render_dataset(tiny, preset="tiny", progress=False)
    after = json.loads((tiny / "manifest.json").read_text())
    assert sha256(target) == before["files"]["teddy/fisheye/0001.png"]["sha256"]  # re-rendered identically
    untouched = "box/perspective/0001.png"
    assert after["files"][untouched]["seconds"] == before["files"][untouched]["seconds"]


def test_shards_partition_the_work_and_merge(tmp_path, tiny):
    for k in (1, 2):
        render_dataset(tmp_path, preset="tiny", shard=f"{k}/2", progress=False)
    merged = load_manifest(tmp_path)
    views = plan(("box", "teddy"), 1, 12)
    assert set(merged["files"]) == {v.relpath for v in views}
    shard_files = [set(json.loads(p.read_text())["files"]) for p in sorted((tmp_path / "manifests").glob("*.json"))]
    assert not (shard_files[0] & shard_files[1])
    assert main(["render", "--out", str(tmp_path), "--merge"]) == 0
    reference = json.loads((tiny / "manifest.json").read_text())["files"]
    # Cycles with fixed seeds is deterministic: shards reproduce the unsharded renders.
    assert all(merged["files"][rel]["sha256"] == reference[rel]["sha256"] for rel in merged["files"])


def test_poses_render_the_whole_datasets_files_and_a_rerun_completes_it(tmp_path):
    """--poses renders a part of the plan (pose 2 of 2 here): the same bytes as a whole run, no other view."""
    options = dict(preset="tiny", scenes=["box"], frames=2, boards=0, size=64, linear=False, progress=False)
    part = render_dataset(tmp_path / "part", poses="2", **options)
    assert set(part["files"]) == {"box/fisheye/0002.png", "box/perspective/0002.png"}
    completed = render_dataset(tmp_path / "part", **options)
    assert set(completed["files"]) == {v.relpath for v in plan(("box",), 2, 0)}
    assert all(completed["files"][rel]["seconds"] == part["files"][rel]["seconds"] for rel in part["files"])
    whole = render_dataset(tmp_path / "whole", **options)
    assert whole["identity"] == completed["identity"] == part["identity"]
    assert ({rel: e["sha256"] for rel, e in whole["files"].items()}
            == {rel: e["sha256"] for rel, e in completed["files"].items()})


@pytest.mark.parametrize("argv,message", [
    (["--preset", "huge"], "unknown preset"),
    (["--scenes", "box,moon"], "unknown scene moon"),
    (["--fov", "0"], "--fov"),
    (["--fov", "361"], "--fov"),
    (["--size", "8"], "--size"),
    (["--samples", "0"], "--samples"),
    (["--shard", "2-3"], "--shard"),
    (["--shard", "0/3"], "--shard"),
    (["--poses", "3"], "--poses must be within 1-2"),
    (["--poses", "0-1"], "--poses must be within 1-2"),
    (["--poses", "2-1"], "--poses range '2-1' is empty"),
    (["--poses", "a"], "--poses wants numbers"),
    (["--dask", "local:0"], "N >= 1"),
    (["--dask", "local:2", "--shard", "1/2"], "give one of them"),
    (["--device", "tpu"], "--device"),
])
def test_bad_render_arguments(tmp_path, capsys, argv, message):
    code = main(["render", "--out", str(tmp_path / "d"), "--quiet"] + argv)
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d").exists()


def test_other_dataset_in_the_folder_is_refused_and_kept(tiny, capsys):
    before = {p: p.stat().st_mtime for p in tiny.rglob("*.png")}
    code = main(["render", "--out", str(tiny), "--preset", "tiny", "--size", "128", "--quiet"])
    assert code == 2 and "different dataset" in capsys.readouterr().err
    assert {p: p.stat().st_mtime for p in tiny.rglob("*.png")} == before


def test_calibrate_without_dataset(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path)]) == 2
    assert "no manifest" in capsys.readouterr().err


def test_ctrl_c_stops_a_render_at_once(tmp_path):
    """Blender renders in native code; Ctrl-C must still end `jdr render` within seconds (it used to
    run on until the view was done) and leave no partial image behind."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    out = tmp_path / "big"
    argv = [sys.executable, "-m", "jdr.cli", "render", "--out", str(out), "--preset", "tiny", "--scenes", "box",
            "--boards", "0", "--size", "1024", "--samples", "4096", "--quiet"]
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               cwd=Path(__file__).resolve().parents[2], env=dict(os.environ, TMPDIR=str(temporary)))
    time.sleep(6)  # imports, scene build, then deep inside the first 1024 px, 4096 spp view
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10)
    finally:
        process.kill()
    assert time.monotonic() - sent < 5, "Ctrl-C took too long"
    assert process.returncode == 130
    assert "interrupted" in process.stderr.read()
    assert not list(out.rglob("*.png")), "no partial image counts as finished"
    assert not list(temporary.iterdir()), "the scene's texture files are gone with the process (issue 46, 10)"


def test_dataset_card_and_croissant_metadata(tiny):
    """`jdr render` (and calibrate) write a datasheet and Croissant JSON-LD that mlcroissant validates
    and reads: the records it yields are the dataset's pairs."""
    readme = (tiny / "README.md").read_text()
    manifest_sha = sha256(tiny / "manifest.json")
    assert manifest_sha in readme
    for needle in ("| box | 1 | 1 |", "| teddy | 1 | 1 |", "coffee: CC0", "## Intended use and limits",
                   "@mastersthesis{lan2020thesis", "Calibration (`calibration.h5`): ", "boards used, reprojection RMS",
                   "predicted map error", "bpy 5.3.0"):
        assert needle in readme, needle
    mlc = pytest.importorskip("mlcroissant", reason="mlcroissant is not installed (pip install -e '.[test]')")
    meta = json.loads((tiny / "croissant.json").read_text())
    files = {d["@id"]: d for d in meta["distribution"]}
    assert files["manifest.json"]["sha256"] == manifest_sha
    assert files["calibration.h5"]["sha256"] == sha256(tiny / "calibration.h5")
    dataset = mlc.Dataset(jsonld=str(tiny / "croissant.json"))  # raises on a validation error
    pairs = sorted((r["pairs/scene"].decode(), r["pairs/frame"].decode()) for r in dataset.records("pairs"))
    assert pairs == [("box", "0001"), ("teddy", "0001")]


def test_verify_passes_on_the_render_and_names_what_changed(tiny, tmp_path, capsys):
    import shutil

    assert main(["verify", str(tiny)]) == 0
    assert "matches its manifest" in capsys.readouterr().out
    copy = tmp_path / "copy"
    shutil.copytree(tiny, copy)
    image = copy / "box" / "fisheye" / "0001.png"
    image.write_bytes(image.read_bytes() + b"\0")  # one byte
    assert main(["verify", str(copy)]) == 1
    out = capsys.readouterr().out
    assert "altered: box/fisheye/0001.png" in out and "1 problems" in out
    (copy / "teddy" / "perspective" / "0001.png").unlink()
    (copy / "box" / "fisheye" / ".0002.tmp.png").write_bytes(b"x")
    assert main(["verify", str(copy)]) == 1
    out = capsys.readouterr().out
    assert "missing: teddy/perspective/0001.png" in out and "extra: box/fisheye/.0002.tmp.png" in out

    # A regeneration elsewhere: compared image by image.
    again = tmp_path / "again"
    shutil.copytree(tiny, again)
    assert main(["verify", str(again), "--reference", str(tiny), "--tolerance", "45"]) == 0
    assert "all identical" in capsys.readouterr().out
    assert main(["verify", str(copy), "--reference", str(tiny), "--tolerance", "45"]) == 1
    capsys.readouterr()

    # The bench's dataset_id is these files.
    results = tmp_path / "r.csv"
    assert main(["bench", "--data", str(tiny), "--methods", "bilinear", "--sigmas", "0", "--quiet",
                 "--out", str(results)]) == 0
    assert main(["verify", str(tiny), "--csv", str(results)]) == 0
    assert "matches these pair files and map" in capsys.readouterr().out
    assert main(["verify", str(copy), "--csv", str(results)]) == 1
    assert "not about these files" in capsys.readouterr().out


def test_verify_names_a_cut_reference_image_without_library_noise(tiny, tmp_path):
    """A reference PNG cut short is a problem of that file, reported by jdr alone: libpng's own
    error line must not reach the terminal (issue 27)."""
    import shutil
    import subprocess
    import sys

    from conftest import REPO

    reference = tmp_path / "reference"
    shutil.copytree(tiny, reference)
    image = reference / "box" / "fisheye" / "0001.png"
    blob = image.read_bytes()
    image.write_bytes(blob[:len(blob) * 2 // 3])
    done = subprocess.run([sys.executable, "-m", "jdr.cli", "verify", str(tiny), "--reference", str(reference),
                           "--tolerance", "45"], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 1, done.stderr
    assert "box/fisheye/0001.png: cannot be compared with the reference" in done.stdout
    assert not done.stderr.strip(), done.stderr


@pytest.mark.parametrize("args, message", [
    (["{tmp}"], "no manifest.json"),
    (["{tmp}/none"], "no such dataset folder"),
    (["{tiny}", "--tolerance", "40"], "--reference and --tolerance go together"),
    (["{tiny}", "--reference", "{tmp}", "--tolerance", "40"], "no jdr dataset"),
    (["{tiny}", "--reference", "{other}", "--tolerance", "40"], "holds another dataset"),
    (["{tiny}", "--reference", "{tiny}", "--tolerance", "-3"], "--tolerance must be"),
    (["{tiny}", "--csv", "{tmp}/none.csv"], "no such file"),
])
def test_verify_bad_input(tiny, tmp_path, capsys, args, message):
    other = tmp_path / "other"
    other.mkdir()
    manifest = json.loads((tiny / "manifest.json").read_text())
    manifest["identity"] = dict(manifest["identity"], seed=99)
    (other / "manifest.json").write_text(json.dumps(manifest))
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{tiny}", str(tiny)).replace("{other}", str(other))
            for a in args]
    assert main(["verify"] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


# --- linear renders and the raw protocol --------------------------------------------------------------------

def test_linear_renders_come_from_the_same_render(tiny):
    from jdr.files import read_linear
    from jdr.isp import srgb_encode

    manifest = json.loads((tiny / "manifest.json").read_text())
    scene_views = {rel: e for rel, e in manifest["files"].items() if e["kind"] != "chessboard"}
    assert len(scene_views) == 4
    for rel, entry in scene_views.items():
        linear = entry["linear"]
        assert linear["path"] == rel[:-4] + ".exr" and linear["same_render"] is True
        assert sha256(tiny / linear["path"]) == linear["sha256"]
        image, png = read_linear(tiny / linear["path"]), jdr.read_image(tiny / rel)
        assert image.shape == png.shape and image.dtype == np.float32
        # The PNG is the Standard view transform of the same pixels: sRGB curve, clipping, dithered 8 bits.
        difference = np.abs(srgb_encode(image) - png) * 255
        assert difference.max() < 1.6 and difference.mean() < 0.45
    assert all("linear" not in e for e in manifest["files"].values() if e["kind"] == "chessboard")


def test_rerun_adds_missing_linear_files_without_touching_the_pngs(tiny, tmp_path):
    import shutil

    copy = tmp_path / "old"
    shutil.copytree(tiny, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    originals = {}
    for rel, entry in manifest["files"].items():
        if "linear" in entry:  # as a dataset rendered before linear files existed
            originals[rel] = entry.pop("linear")
            (copy / originals[rel]["path"]).unlink()
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    stamps = {rel: (copy / rel).stat().st_mtime_ns for rel in manifest["files"]}
    render_dataset(copy, preset="tiny", progress=False)
    after = json.loads((copy / "manifest.json").read_text())
    for rel in manifest["files"]:
        assert (copy / rel).stat().st_mtime_ns == stamps[rel]  # not rewritten
        assert after["files"][rel]["sha256"] == manifest["files"][rel]["sha256"]
    for rel, linear in originals.items():
        assert after["files"][rel]["linear"] == linear  # the same bytes as the first render's
    assert not list(copy.rglob(".*"))


def test_raw_protocol_bench_on_rendered_linear_files(tiny, tmp_path, capsys):
    from benchmark.bench import raw_mosaic, raw_truth, read_results
    from jdr.isp import DEFAULT_CAMERA
    from jdr.noise import PROFILES

    out = tmp_path / "raw.csv"
    assert main(["bench", "--data", str(tiny), "--protocol", "raw", "--noise", "dim", "--noise",
                 "pg:a=0.0005,b=2e-6", "--methods", "bilinear,nlm", "--quiet", "--out", str(out)]) == 0
    rows = read_results(out)
    assert len(rows) == 2 * 2 * 2 and all(r["status"] == "ok" and r["protocol"] == "raw" for r in rows)
    assert {r["noise"] for r in rows} == {"dim", "pg:a=0.0005,b=2e-06"}
    # An independent computation of one row: camera, mosaic, noise, method, shared ISP, PSNR.
    data = PairedDataset(tiny)
    pair = data.load("box", "0001", linear=True)
    bayer = raw_mosaic(pair, "dim", 0, "RGGB")
    row = next(r for r in rows if (r["scene"], r["noise"], r["method"]) == ("box", "dim", "bilinear"))
    assert float(row["sigma"]) == pytest.approx(PROFILES["dim"].equivalent_sigma(bayer), abs=1e-3)
    out_rgb = DEFAULT_CAMERA.process(jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method="bilinear"))
    assert float(row["psnr"]) == pytest.approx(jdr.metrics.psnr(raw_truth(pair), out_rgb, pair.map.mask()), abs=1e-3)
    stabilised = next(r for r in rows if (r["scene"], r["noise"], r["method"]) == ("box", "dim", "nlm"))
    assert float(stabilised["psnr"]) > float(row["psnr"])
    # A re-run adds nothing; the leaderboard groups the raw rows by noise.
    assert main(["bench", "--data", str(tiny), "--protocol", "raw", "--noise", "dim", "--noise",
                 "pg:a=0.0005,b=2e-6", "--methods", "bilinear,nlm", "--quiet", "--out", str(out)]) == 0
    assert len(read_results(out)) == 8
    board = tmp_path / "board.md"
    assert main(["leaderboard", str(out), "--out", str(board)]) == 0
    text = board.read_text()
    assert "raw protocol, noise dim" in text and "| raw dim" in text
    capsys.readouterr()
    assert main(["cite", str(out)]) == 0  # the noise model, its profiles and the transform are cited
    cited = capsys.readouterr().out
    assert all(f"{{{key}," in cited for key in ("foi2008noise", "brooks2019unprocessing", "makitalo2013gat"))


def test_raw_protocol_refuses_a_dataset_without_linear_files(tiny, tmp_path, capsys):
    import shutil

    copy = tmp_path / "nolinear"
    shutil.copytree(tiny, copy)
    (copy / "teddy" / "perspective" / "0001.exr").unlink()
    out = tmp_path / "raw.csv"
    capsys.readouterr()
    assert main(["bench", "--data", str(copy), "--protocol", "raw", "--noise", "dim", "--methods", "bilinear",
                 "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "0001.exr: no linear render" in err and "jdr render --out" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--protocol", "raw"], "needs at least one --noise"),
    (["--protocol", "raw", "--noise", "loud"], "unknown noise profile"),
    (["--protocol", "raw", "--noise", "pg:a=-0.1,b=0"], ">= 0"),
    (["--protocol", "raw", "--noise", "dim", "--sigmas", "5"], "--sigmas is for the srgb and photo protocols"),
    (["--noise", "dim"], "--noise is for --protocol raw"),
    (["--protocol", "raw", "--noise", "dim", "--noise", "Dim"], "--noise lists dim twice"),
])
def test_raw_protocol_bad_arguments(tiny, tmp_path, capsys, argv, message):
    out = tmp_path / "raw.csv"
    capsys.readouterr()
    assert main(["bench", "--data", str(tiny), "--methods", "bilinear", "--quiet", "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def _sha256s(root):
    return {p.relative_to(root).as_posix(): sha256(p) for p in sorted(root.rglob("*"))
            if p.suffix in (".png", ".exr") and not p.name.startswith(".")}


def test_a_dask_render_is_the_serial_render_byte_for_byte(tiny, tmp_path):
    """Two poses, so that fisheye and pinhole views alternate: every view renders alike on its own (the
    camera state is set per view), whether in one process, on two Dask workers or in two shards."""
    pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install -e '.[dask]')")
    options = dict(preset="tiny", scenes=["box"], frames=2, boards=2, progress=False)
    serial = render_dataset(tmp_path / "serial", **options)
    dask = render_dataset(tmp_path / "dask", dask="local:2", **options)
    for k in (1, 2):
        render_dataset(tmp_path / "shards", shard=f"{k}/2", **options)
    reference = _sha256s(tmp_path / "serial")
    assert len(reference) == 2 * 2 * 2 + 2
    assert _sha256s(tmp_path / "dask") == reference and _sha256s(tmp_path / "shards") == reference
    assert dask["identity"] == serial["identity"]
    assert {r: e["sha256"] for r, e in dask["files"].items()} == {r: e["sha256"] for r, e in serial["files"].items()}
    assert {e["device"] for e in dask["files"].values()} == {e["device"] for e in serial["files"].values()}
    assert main(["verify", str(tmp_path / "dask")]) == 0
    # a damaged later fisheye view, rendered again on its own, is the file it was
    damaged = tmp_path / "serial" / "box" / "fisheye" / "0002.png"
    damaged.write_bytes(b"broken")
    render_dataset(tmp_path / "serial", **options)
    assert _sha256s(tmp_path / "serial") == reference


def _gpu():
    from datagen.render import cycles_device

    return cycles_device("auto")


def test_device_gpu_without_a_gpu_is_one_error(tmp_path, capsys):
    if _gpu()[0] == "GPU":
        pytest.skip(f"this machine has a GPU Cycles can use ({_gpu()[1]})")
    code = main(["render", "--out", str(tmp_path / "d"), "--preset", "tiny", "--device", "gpu", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "Cycles sees no GPU" in err and len(err.strip().splitlines()) == 1
    assert not list((tmp_path / "d").rglob("*.png"))


def test_a_gpu_render_lines_up_with_the_analytic_map(tmp_path):
    """Issue 13: GPU renders differ from CPU renders in noise, not in geometry."""
    kind, description = _gpu()
    if kind != "GPU":
        pytest.skip("no GPU that Cycles can use on this machine")
    manifest = render_dataset(tmp_path, preset="tiny", boards=0, device="gpu", progress=False)
    assert {e["device"] for e in manifest["files"].values()} == {description}
    test_render_geometry_matches_the_analytic_map(tmp_path, "box")


def test_fast_settings_are_another_dataset_and_deterministic(tiny, tmp_path, capsys):
    """--fast (light-path limits, no light tree, adaptive sampling): same seed, same files, whatever the
    thread count; other pixels than the reference settings, so another dataset identity."""
    runs = [render_dataset(tmp_path / f"t{threads}", preset="tiny", scenes=["box"], boards=0, fast=True,
                           threads=threads, progress=False) for threads in (1, 2)]
    assert runs[0]["identity"]["fast"] is True and "fast" not in json.loads((tiny / "manifest.json").read_text())[
        "identity"]
    assert _sha256s(tmp_path / "t1") == _sha256s(tmp_path / "t2")
    assert sha256(tmp_path / "t1" / "box" / "fisheye" / "0001.png") != sha256(tiny / "box" / "fisheye" / "0001.png")
    assert "--fast" in (tmp_path / "t1" / "README.md").read_text()
    assert main(["render", "--out", str(tiny), "--preset", "tiny", "--fast", "--quiet"]) == 2
    assert "holds a different dataset" in capsys.readouterr().err


def test_ctrl_c_while_bpy_starts_ends_with_one_line(tmp_path):
    """Ctrl-C while ``import bpy`` runs (native start-up, seconds) used to raise KeyboardInterrupt inside
    it and crash (SIGSEGV) or hang Blender; it must end like any interrupt: one line, exit 130."""
    import subprocess
    import sys
    from pathlib import Path

    script = f"""
import builtins, os, signal, sys
real_import = builtins.__import__
def importing(name, *args, **kwargs):
    if name == "bpy" and "bpy" not in sys.modules:
        os.kill(os.getpid(), signal.SIGINT)  # arrives while bpy starts
    return real_import(name, *args, **kwargs)
builtins.__import__ = importing
from jdr.cli import main
sys.exit(main(["render", "--out", {str(tmp_path / "out")!r}, "--preset", "tiny", "--scenes", "box", "--boards", "0",
               "--size", "64", "--quiet"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 130, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.strip().splitlines()[-1] == "jdr render: interrupted; nothing was rendered"
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").rglob("*.png"))
