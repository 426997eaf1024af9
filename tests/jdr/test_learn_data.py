"""jdr.learn.data: aligned, reproducible training samples from a dataset folder, York's included."""

from pathlib import Path

import numpy as np
import pytest

from jdr.datasets import PairedDataset
from jdr.errors import JdrInputError
from jdr.learn.data import Patches, collate, collate_numpy
from jdr.maps import remap
from jdr.metrics import psnr

YORK = Path(__file__).resolve().parents[3] / "shared" / "york"


def _aligned(data_root, sample):
    """The sample's clean window remapped through its local map, and the full image's remap cropped to the patch."""
    pair = PairedDataset(data_root, map_kind="calibrated" if (Path(data_root) / "calibration.h5").is_file()
                         else None).load(sample.scene, sample.frame)
    oy, ox = sample.origin
    p = sample.target.shape[0]
    full = remap(pair.fisheye, pair.map.map_x, pair.map.map_y)[oy:oy + p, ox:ox + p]
    return remap(sample.clean, sample.map_x, sample.map_y), full


def test_a_sample_is_aligned_and_keeps_the_cfa_phase(tiny_dataset):
    data = Patches(tiny_dataset, patch=32, sigmas=(10, 10), seed=4)
    for index in range(6):
        s = data[index]
        local, full = _aligned(tiny_dataset, s)
        assert s.mask.mean() >= 0.5 and s.bayer.shape[0] % 2 == 0 and s.bayer.shape[1] % 2 == 0
        assert psnr(full[s.mask], local[s.mask]) >= 40.0  # the window and its local map are the full image's
        assert s.window[0] % 2 == 0 and s.window[1] % 2 == 0 and s.pattern == "RGGB"
        # the noise is on the mosaic of the clean window: its residual has the asked sigma
        from jdr.cfa import mosaic

        residual = (s.bayer - mosaic(s.clean, "RGGB"))[2:-2, 2:-2] * 255.0
        assert abs(residual.std() - 10.0) < 2.0


@pytest.mark.skipif(not YORK.is_dir(), reason="the York dataset is not in ../shared/york")
def test_on_york_the_window_reproduces_the_target_patch():
    data = Patches(YORK, patch=128, seed=0, sigmas=(0, 0))
    for index in (0, 1, 2):
        s = data[index]
        local, full = _aligned(YORK, s)
        assert psnr(full[s.mask], local[s.mask]) >= 40.0
        # and the rectified clean window is the pinhole target, as far as the authors' pairs agree
        assert psnr(s.target[s.mask], local[s.mask]) >= 25.0
        assert np.array_equal(s.bayer, s.bayer.clip(0, 1)) and s.sigma == 0.0


def test_the_same_seed_gives_the_same_samples_and_epochs_differ(tiny_dataset):
    a, b = Patches(tiny_dataset, patch=32, seed=7), Patches(tiny_dataset, patch=32, seed=7)
    for index in (0, 3, 9):
        x, y = a[index], b[index]
        assert (x.scene, x.frame, x.origin) == (y.scene, y.frame, y.origin)
        assert np.array_equal(x.bayer, y.bayer) and x.sigma == y.sigma
    first = [(s.scene, s.frame, s.origin, s.sigma) for s in (a[i] for i in range(8))]
    assert len(set(first)) == 8, "samples of one epoch differ"
    a.set_epoch(1)
    assert [(s.scene, s.frame, s.origin, s.sigma) for s in (a[i] for i in range(8))] != first
    assert Patches(tiny_dataset, patch=32, seed=8)[0].sigma != b[0].sigma


# torch's default worker start on Linux (fork), as a user's own DataLoader gets it; Python warns that this test's
# process already runs threads (jdr train starts its workers by forkserver instead)
@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_dataloader_workers_draw_disjoint_reproducible_samples(tiny_dataset):
    torch = pytest.importorskip("torch", reason="PyTorch is not installed (pip install -e '.[learned]')")
    data = Patches(tiny_dataset, patch=32, patches=12, seed=2)
    direct = [data[i].bayer for i in range(12)]
    for workers in (0, 2):
        loader = torch.utils.data.DataLoader(data, batch_size=4, num_workers=workers, collate_fn=collate)
        batches = list(loader)
        assert len(batches) == 3 and isinstance(batches[0]["bayer"], torch.Tensor)
        seen = [b["bayer"][k, :direct[4 * i + k].shape[0], :direct[4 * i + k].shape[1]].numpy()
                for i, b in enumerate(batches) for k in range(4)]
        assert all(np.array_equal(x, y) for x, y in zip(seen, direct, strict=True)), workers


_RANK_SCRIPT = """
import json, sys
import torch
import torch.distributed as dist
from jdr.learn.data import Patches, collate

root, init, rank, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
dist.init_process_group("gloo", init_method=init, rank=rank, world_size=2)
data = Patches(root, patch=32, patches=20, seed=5)
sampler = torch.utils.data.DistributedSampler(data, shuffle=True, seed=0)
seen = []
for epoch in (0, 1):
    sampler.set_epoch(epoch)
    data.set_epoch(epoch)
    for index in sampler:
        s = data[index]
        seen.append([epoch, index, s.scene, s.frame, list(s.origin), s.sigma, float(s.bayer.sum())])
gathered = [None, None]
dist.all_gather_object(gathered, seen)
if rank == 0:
    json.dump(gathered, open(out, "w"))
dist.destroy_process_group()
"""


def test_two_ranks_of_a_gloo_run_draw_disjoint_samples_of_the_single_process_stream(tiny_dataset, tmp_path):
    """torch.distributed on the CPU (gloo, 2 processes): the ranks split every epoch, repeat nothing, and each
    sample is the one a single process draws for that index and epoch."""
    pytest.importorskip("torch", reason="PyTorch is not installed (pip install -e '.[learned]')")
    import subprocess
    import sys

    script, out = tmp_path / "rank.py", tmp_path / "seen.json"
    script.write_text(_RANK_SCRIPT)
    init = f"file://{tmp_path / 'rendezvous'}"
    ranks = [subprocess.Popen([sys.executable, str(script), str(tiny_dataset), init, str(r), str(out)])
             for r in (0, 1)]
    assert [r.wait(timeout=120) for r in ranks] == [0, 0]
    import json

    ranks_seen = json.loads(out.read_text())
    data = Patches(tiny_dataset, patch=32, patches=20, seed=5)
    for epoch in (0, 1):
        mine = [[tuple(map(str, e[2:6])) for e in seen if e[0] == epoch] for seen in ranks_seen]
        indices = [{int(e[1]) for e in seen if e[0] == epoch} for seen in ranks_seen]
        assert indices[0].isdisjoint(indices[1]) and indices[0] | indices[1] == set(range(20))
        assert len(set(mine[0]) | set(mine[1])) == 20  # no patch twice, across the ranks
        data.set_epoch(epoch)
        for seen in ranks_seen:
            for e in (e for e in seen if e[0] == epoch):
                s = data[e[1]]
                assert [s.scene, s.frame, list(s.origin), s.sigma] == e[2:6]
                assert float(s.bayer.sum()) == pytest.approx(e[6], rel=1e-6)


def test_collate_pads_windows_and_marks_them(tiny_dataset):
    data = Patches(tiny_dataset, patch=32, seed=5)
    samples = [data[i] for i in range(5)]
    batch = collate_numpy(samples)
    h, w = max(s.bayer.shape[0] for s in samples), max(s.bayer.shape[1] for s in samples)
    assert batch["bayer"].shape == (5, h, w) and batch["target"].shape == (5, 32, 32, 3)
    for k, s in enumerate(samples):
        assert batch["window_mask"][k].sum() == s.bayer.size
        assert np.array_equal(batch["bayer"][k][batch["window_mask"][k]].reshape(s.bayer.shape), s.bayer)


@pytest.mark.parametrize("kwargs, message", [
    (dict(patch=31), "even number"),
    (dict(patch=4096), "larger than the"),
    (dict(sigmas=(20, 5)), "low <= high"),
    (dict(noises=("indoor",)), "no linear render"),
    (dict(patches=0), "patches must be >= 1"),
    (dict(min_valid=0), "min_valid"),
])
def test_bad_options_are_one_line(tiny_dataset, kwargs, message):
    with pytest.raises(JdrInputError, match=message):
        Patches(tiny_dataset, **{"patch": 32, **kwargs})


def test_a_folder_that_is_no_dataset_is_refused(tmp_path):
    with pytest.raises(JdrInputError, match="no such dataset folder"):
        Patches(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(JdrInputError):
        Patches(tmp_path / "empty")
