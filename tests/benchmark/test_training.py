"""benchmark.train: the loss falls, a resumed run ends where an uninterrupted one does, two processes train as
one DDP run, and bad input is one line."""

import csv
import json
import subprocess
import sys

import pytest
from conftest import REPO

torch = pytest.importorskip("torch", reason="PyTorch is not installed (pip install -e '.[learned]')")

from benchmark import train as driver  # noqa: E402
from benchmark.train import TrainConfig, main, train  # noqa: E402
from jdr.datasets import PairedDataset, dataset_fingerprint  # noqa: E402
from jdr.files import sha256_file  # noqa: E402


def _config(data, **options):
    base = dict(data=(str(data),), steps=30, batch=4, patch=16, lr=3e-3, warmup=2, width=8, checkpoint_every=10)
    return TrainConfig(**(base | options))


def test_training_lowers_the_loss_and_writes_weights_card_and_curve(tiny_dataset, tmp_path):
    out = tmp_path / "run"
    card = train(_config(tiny_dataset, steps=40, validate=str(tiny_dataset), validate_frames=("1",),
                         validate_every=20), out, device="cpu", workers=0, log_every=5, progress=False)
    with open(out / "log.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert rows[0]["step"] == "0" and not rows[0]["loss"] and float(rows[0]["val_psnr"]) > 0  # before training
    rows = rows[1:]
    losses = [float(r["loss"]) for r in rows]
    assert [int(r["step"]) for r in rows] == list(range(5, 45, 5))
    assert sum(losses[-2:]) / 2 < 0.8 * losses[0], losses
    assert [r["val_psnr"] != "" for r in rows] == [int(r["step"]) % 20 == 0 for r in rows]
    for name in ("weights.pt", "checkpoint.pt", "card.json", "curve.png", "config.json"):
        assert (out / name).is_file(), name
    recorded = json.loads((out / "card.json").read_text())
    assert recorded == json.loads(json.dumps(card))
    assert card["steps"] == 40 and card["device"] == "cpu" and card["wall_s"] > 0 and card["env_id"]
    assert card["datasets"][0]["dataset_id"] == dataset_fingerprint(PairedDataset(tiny_dataset))
    assert card["weights_sha256"] == sha256_file(out / "weights.pt") and card["validation"]["psnr"] > 10
    assert not list(out.glob(".*"))


def test_a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one(tiny_dataset, tmp_path, monkeypatch):
    config = _config(tiny_dataset, steps=12, checkpoint_every=4)
    train(config, tmp_path / "whole", device="cpu", workers=0, progress=False)
    save = driver._save

    def interrupted(state, seconds):  # the machine goes away right after the checkpoint of step 8
        save(state, seconds)
        if state.step == 8:
            raise KeyboardInterrupt

    monkeypatch.setattr(driver, "_save", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path / "parts", device="cpu", workers=2, progress=False)
    monkeypatch.setattr(driver, "_save", save)
    assert torch.load(tmp_path / "parts" / "checkpoint.pt", weights_only=False)["step"] == 8
    train(config, tmp_path / "parts", device="cpu", workers=0, progress=False)  # resumed, other worker count
    whole, parts = (torch.load(tmp_path / run / "weights.pt") for run in ("whole", "parts"))
    assert whole.keys() == parts.keys() and all(torch.equal(whole[k], parts[k]) for k in whole)
    with open(tmp_path / "parts" / "log.csv", newline="") as handle:
        assert [int(r["step"]) for r in csv.DictReader(handle)] == [4, 8, 10, 12]


def test_two_processes_train_as_one_distributed_run(tiny_dataset, tmp_path):
    """torchrun --nproc-per-node 2 on the CPU (gloo): one run, rank 0 writes, each rank its own samples."""
    out = tmp_path / "ddp"
    done = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                           "-m", "benchmark.train", "--data", str(tiny_dataset), "--out", str(out), "--steps",
                           "6", "--batch", "2", "--patch", "16", "--width", "8", "--warmup", "1",
                           "--checkpoint-every", "3", "--workers", "0", "--device", "cpu", "--quiet"],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert done.returncode == 0, done.stderr[-2000:]
    card = json.loads((out / "card.json").read_text())
    assert card["steps"] == 6 and (out / "weights.pt").is_file()
    sampler = [list(driver._StepSampler(0, 2, 2, rank, 2)) for rank in (0, 1)]
    assert sampler == [[[0, 1], [4, 5]], [[2, 3], [6, 7]]]  # disjoint, and together every sample once


@pytest.mark.parametrize("argv, message", [
    (["--data", "{missing}"], "no such dataset folder"),
    (["--data", "{tiny}", "--model", "resnet"], "no model 'resnet'"),
    (["--data", "{tiny}", "--patch", "7"], "--patch must be an even number >= 8"),
    (["--data", "{tiny}", "--steps", "0"], "--steps must be a whole number >= 1"),
    (["--data", "{tiny}", "--sigmas", "5"], "--sigmas must be LOW,HIGH"),
    (["--data", "{tiny}", "--patch", "200"], "larger than the"),
    (["--data", "{tiny}", "--scales", "1"], "--scales must be a whole number >= 2"),
    (["--data", "{tiny}", "--model", "ffdnet_separate", "--scales", "3"], "--scales is jdrnet's"),
])
def test_bad_input_is_one_line_and_exit_2(tiny_dataset, tmp_path, capsys, argv, message):
    out = tmp_path / "run"
    argv = [a.format(missing=tmp_path / "missing", tiny=tiny_dataset) for a in argv]
    assert main([*argv, "--out", str(out), "--device", "cpu", "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("benchmark.train: error:") and message in err[0], err
    assert not out.exists()


def test_an_out_folder_of_another_run_is_refused_and_kept(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    train(_config(tiny_dataset, steps=2), out, device="cpu", workers=0, progress=False)
    before = {p.name: sha256_file(p) for p in out.iterdir()}
    assert main(["--data", str(tiny_dataset), "--out", str(out), "--steps", "2", "--lr", "0.5", "--device", "cpu",
                 "--workers", "0", "--quiet"]) == 2
    assert "holds a run of another configuration" in capsys.readouterr().err
    assert {p.name: sha256_file(p) for p in out.iterdir()} == before
