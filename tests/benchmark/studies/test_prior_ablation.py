"""The graph-prior ablation of issue 12: its re-implementation of the default, its graphs and its Wiener step."""

import numpy as np
import pytest

import jdr
from benchmark.studies import prior_ablation as ablation
from jdr.cfa import mosaic
from jdr.methods._glr_kernels import EDGE_OFFSETS
from jdr.metrics import psnr
from jdr.noise import awgn
from jdr.synthetic import synthetic_pair


@pytest.fixture(scope="module")
def noisy_pair():
    fisheye, pinhole, rmap = synthetic_pair(96, 180.0, texture_name="astronaut")
    return awgn(mosaic(fisheye), 15, seed=0, image_id="ablation"), pinhole, rmap


def test_radius_one_variant_is_the_default(noisy_pair):
    """``glr_r1`` (SciPy sparse CG) must reproduce ``joint`` (numba kernels): the other variants
    differ from the default only where they say."""
    bayer, _, rmap = noisy_pair
    default = jdr.rectify(bayer, rmap.map_x, rmap.map_y, method="joint", sigma=15.0)
    again = ablation.run_variant("glr_r1", bayer, rmap.map_x, rmap.map_y, 15.0)
    assert psnr(default, again) > 45.0


@pytest.fixture(scope="module")
def york_chair(york_root):
    from benchmark.bench import noisy_mosaic
    from jdr.datasets import PairedDataset

    pair = PairedDataset(york_root).load("Chair", "0006")
    bayer = noisy_mosaic(pair, 15.0, 0, "RGGB")
    rival = jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method="nlm", sigma=15.0)  # once for every variant
    return bayer, pair, psnr(pair.pinhole, rival, pair.map.mask())


@pytest.mark.parametrize("name", ["glr_r2", "glr_knn", "glr_sensor", "glr_sensor_wiener", "glr_sensor_bm3d_wiener"])
def test_variants_denoise_a_york_frame_better_than_nlm(york_chair, name):
    bayer, pair, rival_psnr = york_chair
    mask, rmap = pair.map.mask(), pair.map
    out = ablation.run_variant(name, bayer, rmap.map_x, rmap.map_y, 15.0)
    assert out.shape == pair.pinhole.shape and np.isfinite(out).all()
    assert psnr(pair.pinhole, out, mask) > rival_psnr


def test_offsets_list_each_undirected_edge_once():
    for radius, count in ((1, 4), (2, 10)):
        offsets = ablation._offsets(radius)
        assert len(offsets) == count == len(set(offsets))
        assert not {(-dy, -dx) for dy, dx in offsets} & set(offsets)
    assert set(ablation._offsets(1)) == set(EDGE_OFFSETS)       # the default's 8-neighbour graph


def test_knn_graph_is_a_laplacian_with_k_edges_a_node():
    rng = np.random.default_rng(0)
    guide = rng.random((3, 20, 24))
    laplacian, degree = ablation.knn_graph(guide, 4, 0.5)
    dense = laplacian.toarray()
    np.testing.assert_allclose(dense, dense.T)
    np.testing.assert_allclose(dense.sum(axis=1), 0.0, atol=1e-5)
    off_diagonal = (dense < 0).sum(axis=1)
    assert (off_diagonal >= 4).all()          # its own 4 nearest, and those that chose it
    np.testing.assert_allclose(np.diag(dense), degree)


def test_dct_wiener_with_the_truth_as_oracle_removes_most_noise():
    rng = np.random.default_rng(1)
    y, x = np.mgrid[:64, :64]
    clean = 0.5 + 0.3 * np.sin(x / 5.0) * np.cos(y / 7.0)
    noisy = clean + rng.normal(0, 0.05, clean.shape)
    out = ablation.dct_wiener(noisy, clean, 0.05)
    assert np.mean((out - clean) ** 2) < 0.2 * np.mean((noisy - clean) ** 2)
    # without noise the filter passes the image through
    np.testing.assert_allclose(ablation.dct_wiener(clean, clean, 1e-6), clean, atol=1e-6)


def test_grouped_wiener_with_the_truth_as_oracle_removes_most_noise():
    rng = np.random.default_rng(2)
    y, x = np.mgrid[:48, :56]
    clean = np.stack([0.5 + 0.3 * np.sin(x / 4.0 + k) * np.cos(y / 6.0) for k in range(3)])
    noisy = clean + rng.normal(0, 0.05, clean.shape)
    out = ablation.grouped_wiener(noisy, clean, np.full(3, 0.05))
    assert out.shape == clean.shape
    assert np.mean((out - clean) ** 2) < 0.2 * np.mean((noisy - clean) ** 2)
    # every pixel lies in some block: nothing is left as the noisy input by accident
    np.testing.assert_allclose(ablation.grouped_wiener(clean, clean, np.full(3, 1e-6)), clean, atol=1e-5)


def test_unknown_variant_exits_2(tmp_path, capsys):
    out = tmp_path / "ablation.csv"
    assert ablation.main(["--york", str(tmp_path), "--out", str(out), "--variants", "joint,nope"]) == 2
    assert "unknown nope" in capsys.readouterr().err
    assert not out.exists()
