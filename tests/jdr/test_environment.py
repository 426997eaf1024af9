"""jdr.environment: the versions recorded with every result are the ones imported."""

import cv2
import h5py
import numba
import numpy as np
import scipy
import skimage

from jdr.environment import capture, environment_id


def test_capture_records_the_imported_versions():
    env = capture()
    packages = env["packages"]
    assert packages["numpy"] == np.__version__
    assert packages["scipy"] == scipy.__version__
    assert packages["scikit-image"] == skimage.__version__
    assert packages["numba"] == numba.__version__
    assert packages["h5py"] == h5py.__version__
    opencv = next(v for k, v in packages.items() if k.startswith("opencv"))
    assert opencv.startswith(cv2.__version__)  # the wheel's version carries a build number after it
    assert packages["colour-demosaicing"] and packages["llvmlite"] and packages["jdr"]
    assert env["python"].count(".") == 2 and env["platform"]


def test_environment_id_names_the_versions():
    env = capture()
    assert environment_id(env) == environment_id(capture())
    assert len(environment_id(env)) == 12
    other = dict(env, packages=dict(env["packages"], numpy="0.0.1"))
    assert environment_id(other) != environment_id(env)
