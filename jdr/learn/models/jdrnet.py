"""``jdrnet``: an end-to-end network from a Bayer fisheye and its reverse map to the rectified image.

Every target pixel reads the 4 x 4 block of raw samples around the point its map
points at, the block starting at even coordinates so that its 16 values always come
in the mosaic's CFA order (a learned resampling: the network sees the sensor's own
samples, not an interpolation of them), with the point's offset inside the block,
the map's local Jacobian (how many sensor pixels one target pixel spans, and which
way: the fisheye's compression towards the rim), the noise level and the valid
mask: 24 channels at the target's resolution. A U-Net (two scales or more) turns them
into the target's RGB (the mosaic's own domain: sRGB for the thesis's protocol), as a
correction of the mean of the four samples nearest the point.

The block's 16 values come in the mosaic's CFA order, so the network is for the
pattern it was trained on (RGGB: what the loader gives by default).

References
----------
- ``ronneberger2015unet``: O. Ronneberger, P. Fischer and T. Brox, "U-Net: convolutional networks for
  biomedical image segmentation", MICCAI 2015: the network's shape.
- ``lan2020thesis``: F. Lan, MSc thesis, York University, 2020: the task (joint demosaicking and
  rectification of a fisheye Bayer image through its reverse map).
"""

from __future__ import annotations

__all__ = ["JDRNet", "block_reads", "receptive_radius", "CHANNELS"]

#: The input channels: 16 raw samples, the 2 offsets in the block, the 4 Jacobian terms, sigma, the mask.
CHANNELS = 24


def block_reads(bayer, map_x, map_y, sigma, valid=None):
    """The 24 input channels (the module docstring) of an RGGB mosaic ``(B, h, w)`` at maps ``(B, P, Q)``.

    ``sigma`` is ``(B,)`` in 8-bit units; ``valid`` ``(B, P, Q)`` (default: points inside the mosaic).
    Returns ``(B, 24, P, Q)``.
    """
    import torch

    b, h, w = bayer.shape
    x0 = torch.floor((map_x - 1.0) / 2.0) * 2.0  # the even column where the 4 x 4 block starts
    y0 = torch.floor((map_y - 1.0) / 2.0) * 2.0
    inside = (map_x >= 0) & (map_y >= 0) & (map_x <= w - 1) & (map_y <= h - 1)
    valid = inside if valid is None else (valid.bool() & inside)
    flat = bayer.reshape(b, -1)
    reads = []
    for dy in range(4):
        rows = (y0 + dy).clamp(0, h - 1).long()
        for dx in range(4):
            cols = (x0 + dx).clamp(0, w - 1).long()
            reads.append(torch.gather(flat, 1, (rows * w + cols).reshape(b, -1)).reshape(map_x.shape))
    offsets = [map_x - x0 - 1.5, map_y - y0 - 1.5]  # in [-0.5, 1.5): where the point lies in the block
    jacobian = _jacobian(map_x, map_y)
    level = (sigma.float() / 255.0).view(-1, 1, 1).expand_as(map_x)
    channels = torch.stack(reads + offsets + jacobian + [level, valid.float()], dim=1)
    return channels * valid.unsqueeze(1).float()


def _jacobian(map_x, map_y):
    """Central differences of the map along the target's x and y (sensor px per target px)."""
    import torch.nn.functional as F

    def grad(values, axis):
        padded = F.pad(values.unsqueeze(1), (1, 1, 1, 1), mode="replicate").squeeze(1)
        if axis == 1:
            return (padded[:, 1:-1, 2:] - padded[:, 1:-1, :-2]) / 2
        return (padded[:, 2:, 1:-1] - padded[:, :-2, 1:-1]) / 2

    return [grad(map_x, 1), grad(map_x, 0), grad(map_y, 1), grad(map_y, 0)]


def _network(width: int, scales: int):
    import torch
    from torch import nn

    def double(cin, cout):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True),
                             nn.Conv2d(cout, cout, 3, padding=1), nn.ReLU(inplace=True))

    class Level(nn.Module):
        """One scale: in, down to the ``below`` coarser scales (each twice the channels), up, out."""

        def __init__(self, cin, cout, below):
            super().__init__()
            self.enter = double(cin, cout)
            # the coarsest scale is a plain double convolution (so a two-scale net keeps its parameter names)
            self.down = double(cout, 2 * cout) if below == 1 else Level(cout, 2 * cout, below - 1)
            self.up = nn.ConvTranspose2d(2 * cout, cout, 2, stride=2)
            self.leave = double(2 * cout, cout)

        def forward(self, x):
            top = self.enter(x)
            return self.leave(torch.cat([top, self.up(self.down(nn.functional.max_pool2d(top, 2)))], dim=1))

    class UNet(Level):
        def __init__(self):
            super().__init__(CHANNELS, width, scales - 1)
            self.out = nn.Conv2d(width, 3, 1)

        def forward(self, x):
            return self.out(super().forward(x))

    return UNet()


def receptive_radius(scales: int) -> int:
    """A bound (target px) on how far an output pixel of a ``scales``-scale network reads its input grid.

    Each 3 x 3 convolution at scale ``k`` adds ``2**k``, each pooling and up-sampling up to
    ``2**k`` more, and the Jacobian's central differences 1 (measured by the gradient: 10, 24 and 52
    px for 2, 3 and 4 scales, within this bound).

    >>> [receptive_radius(s) for s in (2, 3, 4)]
    [11, 27, 59]
    """
    convs = sum(4 * 2**k for k in range(scales - 1)) + 2 * 2 ** (scales - 1)
    return convs + sum(2**k for k in range(1, scales)) + 1


def JDRNet(width: int = 32, scales: int = 2):  # noqa: N802 (a factory that stands for the class)
    """The network (a ``torch.nn.Module``): ``forward(bayer, map_x, map_y, sigma, valid=None)`` -> ``(B, P, Q, 3)``.

    ``bayer`` ``(B, h, w)`` RGGB in [0, 1]; ``map_x``, ``map_y`` ``(B, P, Q)`` into it;
    ``sigma`` ``(B,)`` in 8-bit units. ``width``: the first scale's channels (each coarser scale has
    twice); ``scales``: how many (>= 2; the committed weights have 2).
    """
    if int(scales) < 2:
        raise ValueError(f"jdrnet needs scales >= 2, got {scales}")
    import torch
    from torch import nn

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.width, self.scales = int(width), int(scales)
            self.body = _network(self.width, self.scales)

        def forward(self, bayer, map_x, map_y, sigma, valid=None):
            x = block_reads(bayer, map_x, map_y, sigma, valid)
            step = 2 ** (self.scales - 1)  # each scale halves the grid
            ph, pw = (-x.shape[2]) % step, (-x.shape[3]) % step
            if ph or pw:
                x = nn.functional.pad(x, (0, pw, 0, ph))
            base = x[:, [5, 6, 9, 10]].mean(dim=1, keepdim=True)  # the four samples nearest the point
            rgb = (self.body(x) + base)[:, :, :map_x.shape[1], :map_x.shape[2]]
            if not self.training:  # clipped when used; in training the loss sees (and corrects) overshoot
                rgb = torch.clamp(rgb, 0.0, 1.0)
            return rgb.permute(0, 2, 3, 1)

    return Net()
