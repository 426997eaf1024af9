"""
How far a calibration can be trusted
====================================

``jdr calibrate`` fits OpenCV's fisheye (Kannala-Brandt) model to the chessboards, then says how
well the result is known: the fit's covariance propagated to every pixel of the reverse map (the
predicted map error, as mrcal computes it), the maps of two disjoint halves of the boards, and how
much of the image the corners cover. ``--plot`` draws it; here for the ``tiny`` preset's 12 boards
at 256 px, where the rendered lens is known exactly and the calibrated map can be checked against it.
"""

import os
import subprocess
from pathlib import Path

import h5py
import matplotlib.pyplot as plt
import numpy as np

data_dir = Path(os.environ.get("JDR_GALLERY_DATA", "gallery-data")) / "tiny"
subprocess.run(["jdr", "render", "--preset", "tiny", "--out", str(data_dir), "--quiet"], check=True, capture_output=True)
plot = data_dir.parent / "tiny-trust.png"
done = subprocess.run(["jdr", "calibrate", str(data_dir), "--quiet", "--plot", str(plot)], check=True,
                      capture_output=True, text=True)
print(done.stdout.strip().splitlines()[-1])

with h5py.File(data_dir / "calibration.h5") as f:
    analytic = np.stack([f["analytic/map_x"][()], f["analytic/map_y"][()]])
    calibrated = np.stack([f["calibrated/map_x"][()], f["calibrated/map_y"][()]])
    predicted = f["uncertainty"].attrs["expected_map_error_px"]
valid = (analytic[0] >= 0) & (calibrated[0] >= 0)
error = np.linalg.norm(calibrated - analytic, axis=0)[valid]
print(f"calibrated against exact map: {np.sqrt(np.mean(error ** 2)):.3f} px RMS; predicted {predicted:.3f} px")

fig = plt.figure(figsize=(10, 4.2))
plt.imshow(plt.imread(plot))
plt.axis("off")
fig.tight_layout()
