"""The fine-tunes train on what their methods hand the network, and jdr's weights load as the methods' option.

- a fisheye patch is the fisheye view's pixels at its origin, with the noise it says;
- ``ffdnet_prior``'s sample is the whole image's data term ``H_c y`` where the patch lies;
- each task's whole-image restore with the published network *is* its method
  (``ffdnet[noise_factor=1]``, ``pnp[formulation=direct, noise_level=map]``);
- weights trained by the driver and placed with their card run as ``ffdnet[weights=jdr]`` and
  ``joint[config=pnp, prior=ffdnet, weights=jdr]``; a damaged or missing file is one line.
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
from jdr.errors import JdrInputError  # noqa: E402
from jdr.learn import cards  # noqa: E402
from jdr.learn.data import Patches  # noqa: E402
from jdr.methods import _torch  # noqa: E402
from jdr.methods._same_colour import interpolate_same_colour  # noqa: E402
from jdr.methods.zhang2018 import WEIGHTS  # noqa: E402

pytestmark = pytest.mark.skipif(bool(_torch.missing(WEIGHTS)), reason="the FFDNet weights are not installed")


def _published():
    from jdr.methods.zhang2018 import _network

    net = _network()
    _torch.load_weights(WEIGHTS, net)
    return net.eval()


def test_a_fisheye_patch_is_the_fisheye_at_its_origin_with_its_noise(tiny_dataset):
    patches = Patches(tiny_dataset, patch=16, sigmas=(12.0, 12.0))
    pair = PairedDataset(tiny_dataset).load(*patches.pairs[0])
    for index in range(6):
        p = patches.fisheye_patch(index, 0, 32)
        y0, x0 = p.origin
        assert y0 % 2 == 0 and x0 % 2 == 0 and p.bayer.shape == (32, 32) and p.sigma == 12.0
        source = PairedDataset(tiny_dataset).load(p.scene, p.frame).fisheye
        np.testing.assert_array_equal(p.clean, source[y0:y0 + 32, x0:x0 + 32])
        residual = p.bayer - jdr.cfa.mosaic(p.clean, "RGGB")
        inside = (p.clean > 0.1).all(-1) & (p.clean < 0.9).all(-1)  # away from the clipping
        assert abs(residual[inside].std() * 255 / 12.0 - 1) < 0.25
    assert pair.fisheye.shape[0] >= 32
    with pytest.raises(JdrInputError, match="larger than"):
        patches.fisheye_patch(0, 0, 80)


def test_the_prior_sample_is_the_whole_images_data_term_where_the_patch_lies(tiny_dataset):
    patches = Patches(tiny_dataset, patch=16, sigmas=(0.0, 0.0))
    config = TrainConfig(model="ffdnet_prior", data=(str(tiny_dataset),), patch=16)
    data = PairedDataset(tiny_dataset, map_kind="calibrated")
    for index in range(4):
        s = patches.sample(index, 0)
        sample = TASKS["ffdnet_prior"].sample(patches, index, 0, config)
        pair = data.load(s.scene, s.frame)
        whole = interpolate_same_colour(jdr.cfa.mosaic(pair.fisheye, "RGGB"), pair.map.map_x, pair.map.map_y)
        oy, ox = s.origin
        expected = np.moveaxis(whole, 0, -1)[oy:oy + 16, ox:ox + 16]
        np.testing.assert_allclose(sample["input"][s.mask], expected[s.mask], atol=1e-5)
        assert sample["level"].shape == (8, 8) and np.all(sample["level"] > 0)
        np.testing.assert_array_equal(sample["target"], s.target)


@pytest.fixture(scope="module")
def york_like(tiny_dataset):
    data = PairedDataset(tiny_dataset, map_kind="calibrated")
    pair = data.load(data.scenes[0], data.frames(data.scenes[0])[0])
    noisy = jdr.noise.awgn(jdr.cfa.mosaic(pair.fisheye, "RGGB"), 10.0, 0, image_id="t")
    return noisy, np.asarray(pair.map.map_x, np.float32), np.asarray(pair.map.map_y, np.float32)


def test_the_separate_task_restores_as_the_ffdnet_method(york_like):
    noisy, mx, my = york_like
    ours = np.clip(TASKS["ffdnet_separate"].restore(_published(), noisy, mx, my, 10.0, "RGGB", "cpu"), 0, 1)
    method = jdr.rectify(noisy, mx, my, method="ffdnet", sigma=10.0, noise_factor=1.0, device="cpu")
    np.testing.assert_allclose(ours, method, atol=1e-5)


def test_the_prior_task_restores_as_the_direct_joint_solver(york_like):
    noisy, mx, my = york_like
    ours = np.clip(TASKS["ffdnet_prior"].restore(_published(), noisy, mx, my, 10.0, "RGGB", "cpu"), 0, 1)
    method = jdr.rectify(noisy, mx, my, method="pnp", sigma=10.0, formulation="direct", noise_level="map",
                         device="cpu")
    np.testing.assert_allclose(ours, method, atol=1e-5)


@pytest.fixture(scope="module")
def trained_weights(tiny_dataset, tmp_path_factory):
    """Both fine-tunes, a few steps each, placed as jdr's weights with their cards."""
    root = tmp_path_factory.mktemp("weights")
    for model in ("ffdnet_separate", "ffdnet_prior"):
        out = root / "runs" / model
        config = TrainConfig(model=model, data=(str(tiny_dataset),), steps=3, batch=2, patch=16, lr=1e-3, warmup=1,
                             checkpoint_every=3)
        card = train(config, out, device="cpu", workers=0, progress=False)
        assert card["fine_tuned_from"] and card["steps"] == 3
        (root / "weights").mkdir(exist_ok=True)
        shutil.copy(out / "weights.pt", root / "weights" / f"{model}.pt")
        shutil.copy(out / "card.json", root / "weights" / f"{model}.json")
    return root / "weights"


def test_jdr_weights_run_as_the_methods_option_and_differ_from_the_published(trained_weights, york_like,
                                                                            monkeypatch):
    monkeypatch.setattr(cards, "WEIGHTS_DIR", trained_weights)
    noisy, mx, my = york_like
    published = jdr.rectify(noisy, mx, my, method="ffdnet", sigma=10.0, noise_factor=1.0, device="cpu")
    ours = jdr.rectify(noisy, mx, my, method="ffdnet", sigma=10.0, weights="jdr", device="cpu")
    assert ours.shape == published.shape and np.abs(ours - published).max() > 1e-4
    joint = jdr.rectify(noisy, mx, my, method="joint", config="pnp", prior="ffdnet", weights="jdr", sigma=10.0,
                        formulation="direct", noise_level="map", device="cpu")
    direct = TASKS["ffdnet_prior"].restore(_load("ffdnet_prior", trained_weights), noisy, mx, my, 10.0, "RGGB",
                                           "cpu")
    np.testing.assert_allclose(joint, np.clip(direct, 0, 1), atol=1e-5)
    from jdr.methods import get_method

    assert "jdr_ffdnet_separate" in get_method("ffdnet").citations({"weights": "jdr"})


def _load(name, root):
    from jdr.methods.zhang2018 import _network

    net = _network()
    net.load_state_dict(torch.load(root / f"{name}.pt", weights_only=True))
    return net.eval()


def test_a_damaged_or_missing_jdr_weight_file_is_one_line(trained_weights, tmp_path, monkeypatch, capsys,
                                                          york_like):
    from jdr.cli import main

    shutil.copytree(trained_weights, tmp_path / "w")
    monkeypatch.setattr(cards, "WEIGHTS_DIR", tmp_path / "w")
    noisy, mx, my = york_like
    jdr.write_image(tmp_path / "bayer.png", noisy)
    jdr.maps.write_map(tmp_path / "map.h5", jdr.maps.RectificationMap(mx, my, kind="analytic"))
    argv = ["rectify", str(tmp_path / "bayer.png"), "--map", str(tmp_path / "map.h5"), "--method", "ffdnet",
            "--param", 'weights="jdr"', "--sigma", "10", "--out", str(tmp_path / "out.png")]
    weights = tmp_path / "w" / "ffdnet_separate.pt"
    weights.write_bytes(weights.read_bytes()[:-10] + b"0123456789")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ffdnet_separate.pt: weight file damaged" in err[0], err
    weights.unlink()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ffdnet_separate.pt: weight file missing" in err[0], err
    (tmp_path / "w" / "ffdnet_separate.json").write_text(json.dumps({"model": "x"}))
    assert main(argv) == 2
    assert "model card without the weights' sha256" in capsys.readouterr().err
    assert not (tmp_path / "out.png").exists()
