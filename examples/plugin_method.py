"""A worked example of a jdr method plugin (README, "Your own method").

A plugin is a function ``f(bayer, map_x, map_y, pattern, sigma)`` returning the
rectified ``H x W x 3`` float RGB image; keyword-only parameters are its options.
Benchmark this one without installing anything::

    jdr bench --york ../shared/york --methods bilinear,examples/plugin_method.py:vng_rectify --out my.csv

or declare it as an entry point of the ``jdr.methods`` group in your package's
``pyproject.toml`` (see the README) and call it by name.
"""

import cv2
import numpy as np

from jdr.cfa import OPENCV_BAYER_CODES


def vng_rectify(bayer, map_x, map_y, pattern, sigma, *, median=3):
    """OpenCV VNG demosaick (Chang et al. 1999), a median filter on noisy input, bilinear remap."""
    code = getattr(cv2, f"COLOR_Bayer{OPENCV_BAYER_CODES[pattern]}2RGB_VNG")  # VNG runs on 8 bits only
    rgb = cv2.cvtColor(np.round(np.clip(bayer, 0, 1) * 255).astype(np.uint8), code)
    if sigma and median > 1:
        rgb = cv2.medianBlur(rgb, int(median))
    rgb = rgb.astype(np.float32) / np.float32(255)
    return cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


# What `jdr cite` lists for this method (BibTeX as text; optional).
vng_rectify.cite = """@inproceedings{chang1999vng,
  title = {Color filter array recovery using a threshold-based variable number of gradients},
  author = {Chang, Edward and Cheung, Shiufun and Pan, Davis Y.},
  booktitle = {Sensors, Cameras, and Applications for Digital Photography},
  series = {Proc. SPIE},
  volume = {3650},
  pages = {36--43},
  year = {1999},
  doi = {10.1117/12.342861}
}"""
