"""``jdrnet``: jdr's end-to-end network, from the Bayer fisheye and its reverse map to the rectified image.

One call does both jobs: every target pixel reads the raw samples around the point its
map points at, with the map's local Jacobian, the noise level and the valid mask
(:func:`jdr.learn.models.jdrnet.block_reads`), and a small U-Net turns them into the
rectified RGB (:mod:`jdr.learn.models.jdrnet`). The weights are jdr's own, trained
from scratch on the ``train`` preset only (``python -m benchmark.train --model
jdrnet``); their digest, training data, steps and device are in the model card
``jdr/learn/weights/jdrnet.json``, read before any work.

The network was trained on RGGB mosaics; other layouts are read from the RGGB-aligned
sub-mosaic (the first row and/or column left out, the map shifted to match), so no
sample is reinterpreted. Large targets run in bands of rows with a halo wider than the
network's receptive field, so memory stays bounded and the output is the same as in
one piece. On raw Poisson-Gaussian mosaics (``noise``) it runs through the
variance-stabilising transform (``vst``), as the other denoisers do.

References
----------
- ``jdr_jdrnet``: the model card of the weights (``docs/guide/models.md``).
- ``ronneberger2015unet``: O. Ronneberger, P. Fischer and T. Brox, "U-Net", MICCAI 2015.
- ``lan2020thesis``: F. Lan, MSc thesis, York University, 2020: the task.
"""

from __future__ import annotations

import numpy as np

from ..errors import JdrInputError
from . import _torch
from ._registry import register_method
from .gharbi2016 import check_learned_options, describe_learned

__all__ = ["jdrnet", "jdrnet_rectify", "weight_file", "CARD", "BAND_ROWS", "HALO"]

#: The model card's name in ``jdr/learn/weights/``.
CARD = "jdrnet"
#: Target rows per band (a multiple of every scale's step: the U-Net halves at each scale).
BAND_ROWS = 256
#: The fewest rows of context above and below a band: more than a two-scale network reads (11 px,
#: :func:`jdr.learn.models.jdrnet.receptive_radius`); a deeper network's halo is its own reach.
HALO = 16
#: Where each layout's red sample sits in its 2 x 2 tile: the RGGB-aligned sub-mosaic starts there.
_RED_AT = {"RGGB": (0, 0), "GRBG": (0, 1), "GBRG": (1, 0), "BGGR": (1, 1)}


def weight_file() -> _torch.WeightFile:
    """The committed weights, their sha256 read from the model card (one ``JdrInputError`` line if either is missing)."""
    from ..learn.cards import weight_file as card_weights

    return card_weights(CARD)


def _network():
    from ..learn.cards import read_card
    from ..learn.models.jdrnet import JDRNet

    config = read_card(CARD)["config"]
    return JDRNet(width=int(config["width"]), scales=int(config.get("scales", 2)))


def _halo(scales: int) -> int:
    """Rows of context for a ``scales``-scale network: its reach, in whole steps of its coarsest grid."""
    from ..learn.models.jdrnet import receptive_radius

    step = 2 ** (scales - 1)
    return max(HALO, -(-receptive_radius(scales) // step) * step)


def _aligned(bayer, map_x, map_y, pattern):
    """The RGGB-aligned sub-mosaic and the map into it (points outside or not finite set to -1)."""
    if pattern not in _RED_AT:
        raise JdrInputError(f"jdrnet: pattern must be one of {', '.join(_RED_AT)}, got {pattern!r}")
    dy, dx = _RED_AT[pattern]
    mx = np.nan_to_num(np.asarray(map_x, np.float32) - dx, nan=-1.0, posinf=-1.0, neginf=-1.0)
    my = np.nan_to_num(np.asarray(map_y, np.float32) - dy, nan=-1.0, posinf=-1.0, neginf=-1.0)
    return np.array(np.asarray(bayer, np.float32)[dy:, dx:], order="C"), mx, my  # a writable copy for torch


def jdrnet_rectify(bayer, map_x, map_y, *, pattern="RGGB", sigma=0.0, device="auto", network=None):
    """The rectified ``P x Q x 3`` image in [0, 1] from a mosaic in [0, 1] with white noise ``sigma`` (8-bit units).

    ``network``: a module to run instead of the committed weights (the training driver's), on
    the torch device ``device`` names.
    Target pixels whose map leaves the mosaic are 0.
    """
    torch = _torch.import_torch()
    mosaic, mx, my = _aligned(bayer, map_x, map_y, pattern)
    if network is not None:  # the training driver's module, on its own device ("cuda:1" under torchrun)
        dev, net = device, network
    else:
        dev = _torch.resolve_device(device)
        net = _torch.cached_model(weight_file(), _network, dev)
    h, w = mosaic.shape
    valid = (mx >= 0) & (my >= 0) & (mx <= w - 1) & (my <= h - 1)
    out = np.zeros(mx.shape + (3,), np.float32)
    source = torch.from_numpy(mosaic)[None].to(dev)
    level = torch.tensor([float(sigma)], device=dev)
    rows, halo = mx.shape[0], _halo(net.scales)
    with torch.no_grad():
        for top in range(0, rows, BAND_ROWS):
            low, high = max(top - halo, 0), min(top + BAND_ROWS + halo, rows)
            band = [torch.from_numpy(np.ascontiguousarray(m[low:high]))[None].to(dev) for m in (mx, my)]
            rgb = net(source, band[0], band[1], level)[0].float().cpu().numpy()
            out[top:top + BAND_ROWS] = rgb[top - low:top - low + min(BAND_ROWS, rows - top)]
    out[~valid] = 0.0
    return np.clip(out, 0.0, 1.0)


def _unavailable() -> str:
    """Why ``jdrnet`` cannot run here ("" when it can): PyTorch is absent (the weights are checked per call)."""
    return "" if _torch._has_torch() else f"needs PyTorch: {_torch.INSTALL_HINT}"


def _check(params: dict) -> None:
    check_learned_options(params, weights=(weight_file(),))


def _describe(params: dict) -> dict:
    return describe_learned(params, weights=(weight_file(),))


@register_method("jdrnet", description="jdr's end-to-end network: Bayer fisheye + map -> rectified RGB "
                 "(trained on jdr's train preset)", reference="jdr model card jdr/learn/weights/jdrnet.json",
                 denoises=True, check_options=_check, describe=_describe,
                 cite=("jdr_jdrnet", "ronneberger2015unet", "lan2020thesis", "paszke2019pytorch"),
                 warm_up=_torch.WARM_LEARNED, unavailable=_unavailable())
def jdrnet(bayer, map_x, map_y, *, pattern, sigma=None, device="auto", noise=None, vst=True):
    """Demosaick, denoise and rectify in one network call (see the module docstring).

    ``sigma``: the mosaic's white-noise level in 8-bit units (estimated when None). On raw
    noise (``noise``), with ``vst`` through the variance-stabilising transform.
    """
    if noise is not None and vst:
        from ._vst import stabilised

        return stabilised(jdrnet, bayer, map_x, map_y, pattern=pattern, noise=noise, device=device)
    if sigma is None:
        from ..noise import estimate_noise_sigma

        sigma = estimate_noise_sigma(bayer, map_x, map_y)
    return jdrnet_rectify(bayer, map_x, map_y, pattern=pattern, sigma=float(sigma), device=device)
