"""``jdrnet``, jdr's end-to-end network, as a method.

- weights the driver trained and placed with their card run through ``jdr.rectify`` as the
  training driver's restore does; bands of rows give the image in one piece;
- the committed weights denoise a York frame in every CFA layout, as well in each (skipped without York);
- ``jdr bench`` records its rows like any other method's;
- a damaged or missing weight file, or a card without its digest, is one line and exit 2.
"""

import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="PyTorch is not installed (pip install -e '.[learned]')")

import jdr  # noqa: E402
from benchmark._train_tasks import TASKS  # noqa: E402
from benchmark.train import TrainConfig, train  # noqa: E402
from jdr.datasets import PairedDataset  # noqa: E402
from jdr.learn import cards  # noqa: E402
from jdr.learn.models.jdrnet import CHANNELS, JDRNet, _network, receptive_radius  # noqa: E402
from jdr.methods import jdrnet as module  # noqa: E402
from jdr.metrics import psnr  # noqa: E402

COMMITTED = cards.card_path("jdrnet").is_file()
needs_committed = pytest.mark.skipif(not COMMITTED, reason="jdr's jdrnet weights are not in this checkout")


@pytest.fixture(scope="module")
def tiny_weights(tiny_dataset, tmp_path_factory):
    """jdrnet trained 3 steps on the tiny render, placed as jdr's weights with its card."""
    root = tmp_path_factory.mktemp("jdrnet")
    config = TrainConfig(model="jdrnet", data=(str(tiny_dataset),), steps=3, batch=2, patch=16, warmup=1,
                         checkpoint_every=3, width=8)
    card = train(config, root / "run", device="cpu", workers=0, progress=False)
    (root / "weights").mkdir()
    shutil.copy(root / "run" / "weights.pt", root / "weights" / "jdrnet.pt")
    shutil.copy(root / "run" / "card.json", root / "weights" / "jdrnet.json")
    net = JDRNet(width=8)
    net.load_state_dict(torch.load(root / "weights" / "jdrnet.pt", weights_only=True))
    return root / "weights", net.eval(), card


@pytest.fixture(scope="module")
def noisy_pair(tiny_dataset):
    data = PairedDataset(tiny_dataset, map_kind="calibrated")
    pair = data.load(data.scenes[0], data.frames(data.scenes[0])[0])
    noisy = jdr.noise.awgn(jdr.cfa.mosaic(pair.fisheye, "RGGB"), 10.0, 0, image_id="jdrnet")
    return noisy, np.asarray(pair.map.map_x, np.float32), np.asarray(pair.map.map_y, np.float32), pair


def test_placed_weights_run_as_the_method_and_as_the_driver_validates(tiny_weights, noisy_pair, monkeypatch):
    weights, net, card = tiny_weights
    monkeypatch.setattr(cards, "WEIGHTS_DIR", weights)
    noisy, mx, my, pair = noisy_pair
    mx, my = mx.copy(), my.copy()
    mx[:5] = -1.0  # rows whose map leaves the mosaic on either side
    my[-3:, :7] = -1.0
    out = jdr.rectify(noisy, mx, my, method="jdrnet", sigma=10.0, device="cpu")
    inside = (mx >= 0) & (my >= 0)
    with torch.no_grad():
        direct = net(torch.from_numpy(noisy.copy())[None], torch.from_numpy(mx)[None],
                     torch.from_numpy(my)[None], torch.tensor([10.0]))[0].numpy()
    np.testing.assert_allclose(out[inside], np.clip(direct, 0, 1)[inside], atol=1e-5)
    assert np.all(out[~inside] == 0) and (~inside).any()
    restored = TASKS["jdrnet"].restore(net, noisy, mx, my, 10.0, "RGGB", "cpu")
    # the method's network runs channels-last on the CPU, the driver's as it trains: float32 rounding apart
    np.testing.assert_allclose(restored, out, rtol=0, atol=2e-6)
    assert jdr.get_method("jdrnet").resolved({"device": "cpu"})["weights"] == card["weights_sha256"][:12]
    assert "jdr_jdrnet" in jdr.get_method("jdrnet").citations({})


def test_bands_of_rows_give_the_image_in_one_piece(tiny_weights, noisy_pair, monkeypatch):
    _, net, _ = tiny_weights
    noisy, mx, my, _ = noisy_pair
    whole = module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=net)
    monkeypatch.setattr(module, "BAND_ROWS", 10)
    banded = module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=net)
    np.testing.assert_allclose(banded, whole, atol=1e-5)


def test_the_reach_bounds_what_each_depth_reads():
    """The gradient of one output pixel is zero beyond receptive_radius (less the Jacobian's 1 px) of it."""
    torch.manual_seed(0)
    for scales in (2, 3, 4):
        body = _network(16, scales)
        x = torch.randn(1, CHANNELS, 160, 160, requires_grad=True)
        body(x)[0, :, 80, 80].sum().backward()
        rows = torch.nonzero(x.grad[0].abs().sum(0).sum(1))[:, 0]
        reach = int(max(80 - rows.min(), rows.max() - 80))
        assert 2 ** scales < reach <= receptive_radius(scales) - 1, (scales, reach)


def test_a_deeper_network_trains_loads_from_its_card_and_runs_in_bands(tiny_dataset, noisy_pair, tmp_path,
                                                                       monkeypatch):
    config = TrainConfig(model="jdrnet", data=(str(tiny_dataset),), steps=2, batch=2, patch=16, warmup=1,
                         checkpoint_every=2, width=4, scales=4)
    card = train(config, tmp_path / "run", device="cpu", workers=0, progress=False)
    assert card["config"]["scales"] == 4
    (tmp_path / "weights").mkdir()
    for suffix in ("pt", "json"):
        shutil.copy(tmp_path / "run" / ("weights.pt" if suffix == "pt" else "card.json"),
                    tmp_path / "weights" / f"jdrnet.{suffix}")
    monkeypatch.setattr(cards, "WEIGHTS_DIR", tmp_path / "weights")
    noisy, mx, my, _ = noisy_pair
    trained = module._network().eval()
    trained.load_state_dict(torch.load(tmp_path / "weights" / "jdrnet.pt", weights_only=True))
    assert trained.scales == 4 and module._halo(4) == 64
    np.testing.assert_allclose(jdr.rectify(noisy, mx, my, method="jdrnet", sigma=10.0, device="cpu"),
                               module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=trained),
                               atol=1e-5)
    torch.manual_seed(0)  # untrained, wider, and its correction made larger: every part of its reach shows
    net = JDRNet(width=16, scales=4).eval()
    with torch.no_grad():
        net.body.out.weight.mul_(100.0)
    whole = module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=net)
    monkeypatch.setattr(module, "BAND_ROWS", 16)
    banded = module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=net)
    np.testing.assert_allclose(banded, whole, rtol=0, atol=1e-6)
    monkeypatch.setattr(module, "_halo", lambda scales: 8)  # a two-scale halo is too short for four scales
    assert np.abs(module.jdrnet_rectify(noisy, mx, my, sigma=10.0, device="cpu", network=net) - whole).max() > 1e-4


@pytest.fixture(scope="module")
def york_frame(york_root):
    return PairedDataset(york_root).load("Chair", "0006")


@needs_committed
def test_committed_weights_denoise_a_york_frame_in_every_layout(york_frame):
    pair = york_frame
    rmap, mask = pair.map, pair.map.mask()
    scores = {}
    for pattern in jdr.cfa.PATTERNS:
        bayer = jdr.noise.awgn(jdr.cfa.mosaic(pair.fisheye, pattern), 15, 0, image_id="jdrnet")
        out = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="jdrnet", pattern=pattern, sigma=15, device="cpu")
        scores[pattern] = psnr(pair.pinhole, out, mask)
    bayer = jdr.noise.awgn(jdr.cfa.mosaic(pair.fisheye, "RGGB"), 15, 0, image_id="jdrnet")
    hql = psnr(pair.pinhole, jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="hql"), mask)  # no denoising
    assert min(scores.values()) > hql + 3.0, (scores, hql)
    assert max(scores.values()) - min(scores.values()) < 0.5, scores  # each layout's own samples and noise


@needs_committed
def test_the_bench_records_its_rows(tiny_dataset, tmp_path):
    from benchmark.bench import read_results
    from jdr.cli import main

    out = tmp_path / "run.csv"
    assert main(["bench", "--data", str(tiny_dataset), "--methods", "jdrnet,bilinear", "--sigmas", "10",
                 "--quiet", "--out", str(out)]) == 0
    rows = [r for r in read_results(out) if r["method"] == "jdrnet"]
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert json.loads(rows[0]["params"])["weights"] == json.loads(cards.card_path("jdrnet").read_text())[
        "weights_sha256"][:12]
    assert all(np.isfinite(float(r["psnr"])) and float(r["seconds"]) > 0 for r in rows)
    params = [json.loads(r["params"]) for r in read_results(out)]
    assert len({p["code_sha256"] for p in params}) == 2  # jdrnet's files (its network, its weights) are its own


def test_a_damaged_or_missing_weight_file_is_one_line_and_exit_2(tiny_weights, noisy_pair, tmp_path, monkeypatch,
                                                                capsys):
    from jdr.cli import main

    shutil.copytree(tiny_weights[0], tmp_path / "w")
    monkeypatch.setattr(cards, "WEIGHTS_DIR", tmp_path / "w")
    noisy, mx, my, _ = noisy_pair
    jdr.write_image(tmp_path / "bayer.png", noisy)
    jdr.maps.write_map(tmp_path / "map.h5", jdr.maps.RectificationMap(mx, my, kind="analytic"))
    argv = ["rectify", str(tmp_path / "bayer.png"), "--map", str(tmp_path / "map.h5"), "--method", "jdrnet",
            "--sigma", "10", "--out", str(tmp_path / "out.png")]
    assert main(argv) == 0 and (tmp_path / "out.png").is_file()
    (tmp_path / "out.png").unlink()
    weights = tmp_path / "w" / "jdrnet.pt"
    weights.write_bytes(weights.read_bytes()[:-10] + b"0123456789")
    for damage, message in [(None, "jdrnet.pt: weight file damaged"), ("unlink", "jdrnet.pt: weight file missing"),
                            ("card", "model card without the weights' sha256")]:
        if damage == "unlink":
            weights.unlink()
        elif damage == "card":
            (tmp_path / "w" / "jdrnet.json").write_text(json.dumps({"model": "jdrnet"}))
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out.png").exists()
