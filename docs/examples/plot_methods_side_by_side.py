"""
Four methods on one noisy mosaic
================================

One fisheye render is sampled to an RGGB mosaic with Gaussian noise of sigma 15 (8-bit units), and
four methods rectify it: bilinear demosaicking and remap (the thesis's baseline), Malvar 2004 and
remap (``hql``), Malvar, non-local means and remap (``nlm``), and the joint graph-Laplacian solver
(``joint``), which reconstructs the rectified image directly from the Bayer samples. PSNR and SSIM
are over the valid mask, against the pinhole render.
"""

import os
import subprocess
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import jdr
from jdr.datasets import PairedDataset

data_dir = Path(os.environ.get("JDR_GALLERY_DATA", "gallery-data")) / "tiny"
subprocess.run(["jdr", "render", "--preset", "tiny", "--out", str(data_dir), "--quiet"], check=True, capture_output=True)
subprocess.run(["jdr", "calibrate", str(data_dir), "--quiet"], check=True, capture_output=True)

pair = PairedDataset(data_dir).load("teddy", "0001")
sigma = 15
bayer = jdr.noise.awgn(jdr.cfa.mosaic(pair.fisheye, "RGGB"), sigma=sigma, seed=0, image_id="teddy/0001")
mask = pair.map.mask()
methods = ["bilinear", "hql", "nlm", "joint"]
outputs = {m: jdr.rectify(bayer, pair.map.map_x, pair.map.map_y, method=m, sigma=sigma) for m in methods}

fig, axes = plt.subplots(1, len(methods) + 1, figsize=(14, 3.4))
axes[0].imshow(np.clip(pair.pinhole, 0, 1))
axes[0].set_title("pinhole render (truth)")
for ax, (name, image) in zip(axes[1:], outputs.items()):
    ax.imshow(np.clip(image, 0, 1))
    ax.set_title(f"{name}\n{jdr.metrics.psnr(pair.pinhole, image, mask):.2f} dB / "
                 f"{jdr.metrics.ssim(pair.pinhole, image, mask):.3f}")
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()
