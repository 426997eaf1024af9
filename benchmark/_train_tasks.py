"""What each model of the training driver learns: its samples, its prediction, and the method it validates as.

A :class:`Task` ties a network to the place it takes in a method, so that it trains on
what that method will hand it and validates as that method, on whole images:

- ``jdrnet``: the Bayer window and its local map -> the pinhole patch
  (:mod:`jdr.learn.models.jdrnet`; trained from scratch).
- ``ffdnet_separate``: FFDNet in the *separate* pipeline ``ffdnet``: Malvar's demosaick
  of a noisy fisheye patch, told ``sigma / 255`` -> the clean fisheye patch. Fine-tuned
  from the published colour weights.
- ``ffdnet_prior``: FFDNet as the prior of the joint solver ``pnp`` (``joint[config=pnp]``):
  the data term ``H_c y`` (3.1) of a rectified patch, told its exact per-pixel noise std
  (:func:`jdr.methods.venkatakrishnan2013.data_term_std`, pooled to FFDNet's half-resolution
  map) -> the pinhole patch: the rectified domain's correlated noise and the one-colour
  interpolation's aliasing, which the published weights never saw. Fine-tuned from them.

Each task's ``sample`` runs in the loader's workers (NumPy only); ``predict`` gives
``(output, target, mask)`` as ``B x P x P x 3`` and ``B x P x P`` tensors; ``restore`` is the
method on one whole mosaic with the network in training.

References
----------
- ``zhang2018ffdnet``: K. Zhang, W. Zuo, L. Zhang, "FFDNet", IEEE TIP 27(9), 2018.
- ``lan2020thesis``: F. Lan, MSc thesis, York University, 2020, (3.1): the data term.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Task", "TASKS"]

#: Pixels at a fisheye patch's border left out of the loss (the convolutions' zero padding).
BORDER = 4


@dataclass(frozen=True)
class Task:
    """A trainable model: how to build it, what it learns from, and how it restores a whole image."""

    build: Callable  # (config) -> torch.nn.Module (fine-tunes load their published weights here)
    sample: Callable  # (Patches, index, epoch, config) -> a sample (in a loader worker)
    collate: Callable  # list of samples -> batch of tensors
    predict: Callable  # (model, batch, device) -> (output, target, mask)
    restore: Callable  # (model, bayer, map_x, map_y, sigma, pattern, device) -> H x W x 3 NumPy image
    fine_tune: bool = False
    lr: float = 1e-3  # --lr's default: a fine-tune moves the published weights gently


# -- jdrnet ---------------------------------------------------------------------------------------

def _jdrnet_build(config):
    from jdr.learn.models.jdrnet import JDRNet

    return JDRNet(width=config.width, scales=config.scales)


def _jdrnet_sample(folder, index, epoch, config):
    return folder.sample(index, epoch)


def _jdrnet_collate(samples):
    from jdr.learn.data import collate

    return collate(samples)


def _jdrnet_predict(model, batch, device):
    out = model(batch["bayer"].to(device), batch["map_x"].to(device), batch["map_y"].to(device),
                batch["sigma"].to(device), batch["mask"].to(device))
    return out, batch["target"].to(device), batch["mask"].to(device)


def _jdrnet_restore(model, bayer, map_x, map_y, sigma, pattern, device):
    from jdr.methods.jdrnet import jdrnet_rectify

    return jdrnet_rectify(bayer, map_x, map_y, pattern=pattern, sigma=sigma, device=str(device), network=model)


# -- FFDNet, fine-tuned ---------------------------------------------------------------------------

def _ffdnet_build(config):
    from jdr.methods import _torch
    from jdr.methods.zhang2018 import WEIGHTS, _network

    net = _network()
    _torch.load_weights(WEIGHTS, net)  # the fine-tune starts from the published colour model
    return net


def _stack(samples):
    import torch

    return {name: torch.from_numpy(np.stack([s[name] for s in samples])) for name in samples[0]}


def _ffdnet_predict(model, batch, device):
    x = batch["input"].to(device).permute(0, 3, 1, 2)
    out = model(x, batch["level"].to(device)[:, None]).permute(0, 2, 3, 1)
    return out, batch["target"].to(device), batch["mask"].to(device)


def _network_denoiser(model, device):
    """``D(image, level)`` of :func:`jdr.methods.zhang2018.ffdnet_denoise` with the network in training."""
    from jdr.methods.zhang2018 import ffdnet_denoise

    def denoise(image, level):
        return ffdnet_denoise(image, level, device=str(device), network=model)

    return denoise


def _separate_sample(folder, index, epoch, config):
    from jdr.methods.baselines import demosaick

    patch = folder.fisheye_patch(index, epoch, config.patch)
    half = config.patch // 2
    mask = np.zeros((config.patch, config.patch), bool)
    mask[BORDER:-BORDER, BORDER:-BORDER] = True
    return {"input": np.asarray(demosaick(patch.bayer, patch.pattern, algorithm="malvar2004"), np.float32),
            "level": np.full((half, half), patch.sigma / 255.0, np.float32), "target": patch.clean, "mask": mask}


def _separate_restore(model, bayer, map_x, map_y, sigma, pattern, device):
    from jdr.methods.zhang2018 import separate_pipeline

    return separate_pipeline(bayer, map_x, map_y, pattern=pattern, sigma=sigma, noise_factor=1.0,
                             denoise=_network_denoiser(model, device), always=True)


def _prior_sample(folder, index, epoch, config):
    from jdr.methods.venkatakrishnan2013 import prior_input

    s = folder.sample(index, epoch)
    image, level = prior_input(s.bayer, s.map_x, s.map_y, s.pattern, s.sigma)
    return {"input": image, "level": level, "target": s.target, "mask": s.mask}


def _prior_restore(model, bayer, map_x, map_y, sigma, pattern, device):
    from jdr.methods.venkatakrishnan2013 import prior_input

    image, level = prior_input(bayer, map_x, map_y, pattern, sigma)
    return _network_denoiser(model, device)(image, level)


#: The models the driver trains, by ``--model``.
TASKS = {
    "jdrnet": Task(_jdrnet_build, _jdrnet_sample, _jdrnet_collate, _jdrnet_predict, _jdrnet_restore),
    "ffdnet_separate": Task(_ffdnet_build, _separate_sample, _stack, _ffdnet_predict, _separate_restore,
                            fine_tune=True, lr=5e-5),
    "ffdnet_prior": Task(_ffdnet_build, _prior_sample, _stack, _ffdnet_predict, _prior_restore, fine_tune=True,
                         lr=5e-5),
}
