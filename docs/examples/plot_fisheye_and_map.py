"""
A fisheye view, its pinhole truth and the reverse map
=====================================================

The ``tiny`` preset renders each pose twice with Blender: an equidistant 180 deg fisheye view and
a 16 mm / 36 mm pinhole view from the same camera. The reverse map gives, for every pinhole pixel,
where it lies on the fisheye sensor; remapping the fisheye view through it recovers the pinhole's
geometry. Colour shows the local scale of the map: below 1 the rectified image up-samples the
sensor, which is where demosaicking and rectifying separately smear the noise most.
"""

import os
import subprocess
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np

import jdr
from jdr.datasets import PairedDataset

data_dir = Path(os.environ.get("JDR_GALLERY_DATA", "gallery-data")) / "tiny"
subprocess.run(["jdr", "render", "--preset", "tiny", "--out", str(data_dir), "--quiet"], check=True, capture_output=True)
subprocess.run(["jdr", "calibrate", str(data_dir), "--quiet"], check=True, capture_output=True)

pair = PairedDataset(data_dir).load("box", "0001")
rmap = pair.map
remapped = cv2.remap(pair.fisheye, rmap.map_x, rmap.map_y, cv2.INTER_LINEAR)
# the map's local scale: sensor pixels per rectified pixel (square root of the Jacobian's determinant)
dxdx, dxdy = np.gradient(rmap.map_x, axis=1), np.gradient(rmap.map_x, axis=0)
dydx, dydy = np.gradient(rmap.map_y, axis=1), np.gradient(rmap.map_y, axis=0)
scale = np.sqrt(np.abs(dxdx * dydy - dxdy * dydx))
scale[~rmap.mask()] = np.nan

fig, axes = plt.subplots(1, 4, figsize=(13, 3.6))
for ax, image, title in zip(axes[:3], (pair.fisheye, pair.pinhole, remapped),
                            ("fisheye render", "pinhole render (truth)", "fisheye remapped")):
    ax.imshow(np.clip(image, 0, 1))
    ax.set_title(title)
shown = axes[3].imshow(scale, cmap="viridis")
axes[3].set_title("local scale of the map")
fig.colorbar(shown, ax=axes[3], fraction=0.046)
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()
print(f"PSNR of the remapped render against the pinhole render: "
      f"{jdr.metrics.psnr(pair.pinhole, remapped, rmap.mask()):.2f} dB over the valid mask")
