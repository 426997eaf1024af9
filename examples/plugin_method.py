"""A worked example of a jdr method plugin (docs/tutorials/own-method.md).

A plugin is a function ``f(bayer, map_x, map_y, pattern, sigma)`` returning the
rectified ``H x W x 3`` float RGB image; keyword-only parameters are its options.
Try this one on one frame of a dataset, from any folder (it names itself by its full path)::

    python path/to/examples/plugin_method.py --york ../shared/york      # or: --data DIR (a jdr render)

then benchmark it without installing anything, naming it as ``FILE.py:FUNCTION``::

    jdr bench --york ../shared/york --methods bilinear,path/to/examples/plugin_method.py:vng_rectify --out my.csv

or declare it as an entry point of the ``jdr.methods`` group in your package's
``pyproject.toml`` (docs/guide/plugins.md) and call it by name.
"""

import argparse
import sys
from pathlib import Path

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


# Its name in result files and leaderboards (optional; without it: plugin_method:vng_rectify).
# One name whatever path spells the file; rows made by other source are stale (jdr bench says so).
vng_rectify.name = "vng"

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


def main(argv=None) -> int:
    """Bench this plugin beside ``bilinear`` and ``hql`` on one frame per scene at sigma 15."""
    from jdr.cli import main as jdr

    parser = argparse.ArgumentParser(description="try the VNG plugin on one frame per scene")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--york", help="the York dataset's folder")
    where.add_argument("--data", help="a dataset made by jdr render and jdr calibrate")
    parser.add_argument("--out", default="plugin_try.csv")
    args = parser.parse_args(argv)
    spec = f"{Path(__file__).resolve()}:vng_rectify"
    source = ["--york", args.york] if args.york else ["--data", args.data]
    status = jdr(["bench", *source, "--max-frames", "1", "--sigmas", "15", "--methods", f"bilinear,hql,{spec}",
                  "--out", args.out])
    if status == 0:
        status = jdr(["leaderboard", args.out])
        print(f"\nThe whole sweep: jdr bench {' '.join(source)} --methods bilinear,hql,{spec} --out my.csv")
    return status


if __name__ == "__main__":
    sys.exit(main())
