"""DemosaicNet: the learned demosaicker of Gharbi et al. (2016), then the remap.

Gharbi, Chaurasia, Paris and Durand, "Deep joint demosaicking and denoising",
ACM Transactions on Graphics 35(6) (SIGGRAPH Asia), 2016. The network is the
authors' released Bayer model (the ``demosaicnet`` package, MIT licence,
github.com/mgharbi/demosaicnet; weights ``demosaicnet/data/bayer.pth``): 15
valid 3 x 3 convolutions of 64 features on the 2 x 2-packed mosaic, a
mask/filter product, a transposed-convolution upsampler and a full-resolution
skip stage. It is the noise-free model (the noise-aware one of the paper is not
released): it does not denoise, so it is the learned rival at sigma 0.

How the mosaic reaches it. The network was trained on the GRBG phase and with
valid convolutions it crops 31 px on each side. The mosaic is padded by
reflection (which keeps each pixel's colour: pixel ``-k`` takes pixel ``k``'s
value, of the same parity) by 32 or 33 px, the odd amount on the sides where
the pattern must move by one pixel to become GRBG, and the output is cut back
to the mosaic's grid; ``tests/jdr/methods/test_learned.py`` checks all four
patterns on Kodak crops. Large mosaics run in tiles of :data:`TILE` px, exact
because the convolutions are valid (the tile offsets are even, as the packing
needs).

References
----------
- ``gharbi2016``: M. Gharbi, G. Chaurasia, S. Paris, F. Durand, "Deep joint demosaicking and
  denoising", ACM TOG 35(6), 2016.
- ``demosaicnet_package``: the ``demosaicnet`` package and its released Bayer weights (MIT
  licence).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ..maps import REMAP_REACH, check_interpolation, remap, source_part
from . import _torch
from ._registry import register_method

__all__ = ["demosaicnet_demosaick", "demosaicnet", "WEIGHTS", "TILE", "REACH"]

WEIGHTS = _torch.WeightFile("demosaicnet", "demosaicnet/data/bayer.pth",
                            "a90f45c34b89fea3faf49060687839a7d191d302f597a302b31d1bbc021ff7d8",
                            "demosaicnet 0.0.14 (PyPI), MIT licence, M. Gharbi")

#: Output tile side (even) of a large mosaic; 64 features at full resolution stay about 300 MB.
TILE = 1024
#: Pixels the valid convolutions remove on each side.
CROP = 31
#: How far (px) the network's output reads the mosaic: what its valid convolutions remove.
REACH = CROP
#: The (row, column) shift of each pattern's tile onto the network's GRBG.
_PHASE = {"GRBG": (0, 0), "RGGB": (0, 1), "BGGR": (1, 0), "GBRG": (1, 1)}


def _network():
    """The released Bayer model's layers (``demosaicnet.BayerDemosaick(pad=False)``), names as in its file."""
    torch = _torch.import_torch()
    from torch import nn

    class BayerDemosaick(nn.Module):
        def __init__(self, depth=15, width=64):
            super().__init__()
            layers = [("pack_mosaic", nn.Conv2d(3, 4, 2, stride=2))]
            for i in range(depth):
                layers += [(f"conv{i + 1}", nn.Conv2d(4 if i == 0 else width, 2 * width if i == depth - 1 else width,
                                                      3)), (f"relu{i + 1}", nn.ReLU(inplace=True))]
            self.width = width
            self.main_processor = nn.Sequential(OrderedDict(layers))
            self.residual_predictor = nn.Conv2d(width, 12, 1)
            self.upsampler = nn.ConvTranspose2d(12, 3, 2, stride=2, groups=3)
            self.fullres_processor = nn.Sequential(OrderedDict([("post_conv", nn.Conv2d(6, width, 3)),
                                                         ("post_relu", nn.ReLU(inplace=True)),
                                                         ("output", nn.Conv2d(width, 3, 1))]))

        def forward(self, mosaic):
            features = self.main_processor(mosaic)
            residual = self.residual_predictor(features[:, :self.width] * features[:, self.width:])
            upsampled = self.upsampler(residual)
            crop = (mosaic.shape[-1] - upsampled.shape[-1]) // 2
            cropped = mosaic[..., crop:mosaic.shape[-2] - crop, crop:mosaic.shape[-1] - crop]
            return self.fullres_processor(torch.cat([cropped, upsampled], 1))

    return BayerDemosaick()


def demosaicnet_demosaick(bayer: np.ndarray, pattern: str = "RGGB", *, device: str = "auto") -> np.ndarray:
    """Demosaick an ``H x W`` float mosaic in [0, 1] with DemosaicNet; ``H x W x 3`` float32 RGB.

    Parameters
    ----------
    bayer : ndarray
        Even-sized mosaic, float in [0, 1].
    pattern : {"RGGB", "BGGR", "GRBG", "GBRG"}
        Colour of the mosaic's top-left 2 x 2 tile.
    device : {"auto", "cpu", "gpu"}
        Where PyTorch runs (``auto``: CUDA where present).
    """
    torch = _torch.import_torch()

    device = _torch.resolve_device(device)
    torch.set_num_threads(_torch.torch_threads())
    h, w = bayer.shape
    py, px = _PHASE[pattern]
    top, left = CROP + 1 + py, CROP + 1 + px
    padded = np.pad(np.asarray(bayer, np.float32), ((top, top), (left, left)), mode="reflect")
    # GRBG in the padded frame: the network's input is the mosaic spread on three channels
    masked = np.zeros((1, 3) + padded.shape, np.float32)
    masked[0, 1, 0::2, 0::2] = padded[0::2, 0::2]
    masked[0, 0, 0::2, 1::2] = padded[0::2, 1::2]
    masked[0, 2, 1::2, 0::2] = padded[1::2, 0::2]
    masked[0, 1, 1::2, 1::2] = padded[1::2, 1::2]
    out_h, out_w = padded.shape[0] - 2 * CROP, padded.shape[1] - 2 * CROP
    out = np.empty((3, out_h, out_w), np.float32)
    net = _torch.cached_model(WEIGHTS, _network, device)
    with torch.inference_mode():
        for y in range(0, out_h, TILE):
            for x in range(0, out_w, TILE):
                th, tw = min(TILE, out_h - y), min(TILE, out_w - x)
                tile = torch.from_numpy(masked[..., y:y + th + 2 * CROP, x:x + tw + 2 * CROP]).to(device)
                out[:, y:y + th, x:x + tw] = _torch.to_numpy(net(tile)[0])
    r0, c0 = top - CROP, left - CROP
    return np.ascontiguousarray(out[:, r0:r0 + h, c0:c0 + w].transpose(1, 2, 0))


def describe_learned(params: dict, weights=(WEIGHTS,)) -> dict:
    """What a learned method's options resolve to: the device that runs it and its weights' digests."""
    return {"device": _torch.resolve_device(params.get("device", "auto")),
            "weights": ",".join(f.sha256[:12] for f in weights)}


def check_learned_options(params: dict, weights=(WEIGHTS,)) -> None:
    """Refuse a bad device (``gpu`` without CUDA) or a missing or damaged weight file, before any work."""
    _torch.check_device(params.get("device", "auto"))
    if "interpolation" in params:
        check_interpolation(params["interpolation"])
    for file in weights:
        _torch.weight_path(file)


@register_method("demosaicnet", description="DemosaicNet (Gharbi 2016, noise-free Bayer model) + bilinear remap",
                 reference="Gharbi, Chaurasia, Paris, Durand, ACM TOG (SIGGRAPH Asia) 2016",
                 check_options=check_learned_options, describe=describe_learned,
                 cite=("gharbi2016", "demosaicnet_package", "paszke2019pytorch", "bradski2000opencv"),
                 warm_up=_torch.WARM_LEARNED, unavailable=_torch.missing(WEIGHTS))
def demosaicnet(bayer, map_x, map_y, *, pattern, sigma=None, device="auto", interpolation="linear"):
    """Demosaick with DemosaicNet (:func:`demosaicnet_demosaick`), then remap.

    ``sigma`` is ignored: the released model does not denoise. It runs on the part of the mosaic
    the map reads (:func:`jdr.maps.source_part`), which gives the same image.
    """
    bayer, map_x, map_y = source_part(bayer, map_x, map_y, margin=REACH + REMAP_REACH)
    return remap(demosaicnet_demosaick(bayer, pattern, device=device), map_x, map_y, interpolation=interpolation)
