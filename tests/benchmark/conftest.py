"""A tiny synthetic dataset in the layout ``jdr render`` writes (pairs + calibration.h5)."""

from dataclasses import replace

import pytest

from jdr import write_image
from jdr.maps import write_map
from jdr.synthetic import synthetic_pair

SCENES = {"planes": ("astronaut", "coffee"), "smooth": ("smooth", "chelsea")}
SIZE = 64


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny_dataset")
    rmap = None
    for scene, textures in SCENES.items():
        for index, texture in enumerate(textures, start=1):
            fisheye, pinhole, rmap = synthetic_pair(SIZE, 180.0, texture_name=texture, supersample=2)
            write_image(root / scene / "fisheye" / f"{index:04d}.png", fisheye)
            write_image(root / scene / "perspective" / f"{index:04d}.png", pinhole)
    write_map(root / "calibration.h5", rmap, replace(rmap, kind="calibrated"))
    return root
