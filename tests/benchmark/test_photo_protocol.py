"""jdr bench --protocol photo: a demosaicked fisheye photo through photo pipelines, scored as the srgb rows."""

import json

import cv2
import numpy as np
import pytest

from benchmark.bench import read_results
from benchmark.cite import collect
from benchmark.leaderboard import leaderboard, load_results
from jdr.cli import main
from jdr.datasets import PairedDataset
from jdr.metrics import psnr
from jdr.noise import awgn


@pytest.fixture(scope="module")
def photo_rows(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("photo") / "photo.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--protocol", "photo", "--sigmas", "0,15", "--quiet",
                 "--methods", "photo[antialias=false],photo,photo[denoise=nlm]", "--out", str(out)]) == 0
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "bilinear", "--sigmas", "0,15", "--quiet",
                 "--out", str(out)]) == 0
    return out, read_results(out)


def test_a_photo_row_is_the_remap_of_the_noisy_render(tiny_dataset, photo_rows):
    """Recomputed without jdr's resampling: the fisheye render, the seeded noise on every colour, cv2.remap."""
    _, rows = photo_rows
    data = PairedDataset(tiny_dataset, map_kind="calibrated")
    plain = [r for r in rows if r["method"] == "photo[antialias=false]"]
    assert len(plain) == 2 * 2 * 2 and all(r["status"] == "ok" and r["protocol"] == "photo" for r in plain)
    assert json.loads(plain[0]["params"]) == {"interpolation": "linear", "antialias": False, "denoise": "none"}
    for row in plain:
        pair = data.load(row["scene"], row["frame"])
        noisy = awgn(pair.fisheye, float(row["sigma"]), 0, image_id=f"{row['scene']}/{row['frame']}")
        assert noisy.ndim == 3 and (float(row["sigma"]) == 0) == np.array_equal(noisy, pair.fisheye)
        mx, my = (np.nan_to_num(m, nan=-1e4).astype(np.float32) for m in (pair.map.map_x, pair.map.map_y))
        image = cv2.remap(noisy, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        assert float(row["psnr"]) == pytest.approx(psnr(pair.pinhole, image, pair.map.mask()), abs=2e-3)


def test_the_photo_protocol_stands_beside_the_mosaic_one(photo_rows):
    """Full colour in beats the mosaic at sigma 0; the denoiser runs at sigma 15 and not at 0; the tiny set's map
    magnifies everywhere, so anti-aliasing changes nothing; the leaderboard ranks the protocols apart and cite
    names the pipelines' works."""
    out, rows = photo_rows

    def mean(method, sigma):
        return np.mean([float(r["psnr"]) for r in rows if r["method"] == method and r["sigma"] == sigma])

    assert mean("photo[antialias=false]", "0") > mean("bilinear", "0") + 2.0
    assert abs(mean("photo[denoise=nlm]", "15") - mean("photo", "15")) > 0.05
    assert mean("photo[denoise=nlm]", "0") == mean("photo", "0")
    assert mean("photo[antialias=false]", "15") == mean("photo", "15")
    board = leaderboard(load_results([out]))
    assert set(board.loc[board["protocol"] == "photo", "method"]) == {"photo", "photo[antialias=false]",
                                                                      "photo[denoise=nlm]"}
    assert set(board.loc[board["protocol"] == "srgb", "method"]) == {"bilinear"}
    assert set(board.loc[board["protocol"] == "photo", "sigma"]) == {0.0, 15.0}
    assert (board.groupby(["protocol", "sigma"])["rank"].min() == 1).all()
    keys = collect([out]).keys
    assert {"williams1983pyramidal", "buades2005", "bradski2000opencv"} <= set(keys)


@pytest.mark.parametrize("extra, message", [
    (["--methods", "photo"], "run it with --protocol photo"),
    (["--protocol", "photo", "--methods", "photo,bilinear"], "'bilinear' reads a mosaic"),
    (["--protocol", "photo", "--methods", "photo[interpolation=bicubic]"], "interpolation must be one of"),
    (["--protocol", "photo", "--methods", "photo[nosuch=1]"], "unknown option 'nosuch'"),
    (["--protocol", "photo", "--methods", "photo[antialias=2]"], "antialias must be true or false"),
    (["--protocol", "photo", "--noise", "dim"], "the photo protocol takes --sigmas"),
])
def test_bad_photo_protocol_input_is_one_line_and_exit_2(tiny_dataset, tmp_path, capsys, extra, message):
    out = tmp_path / "run.csv"
    code = main(["bench", "--data", str(tiny_dataset), "--quiet", "--out", str(out)] + extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert not out.exists()
