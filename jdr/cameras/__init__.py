"""Camera models: fisheye lenses and the pinhole target (thesis section 4.1; ``SPEC.md`` sections 2 and 7).

Every lens maps camera-frame rays (x right, y down, z forward) to pixels in
0-based pixel-centre coordinates and back (``project`` / ``unproject``), on
frames of any ``width x height``:

- :class:`Equidistant`, :class:`Equisolid`, :class:`Stereographic`,
  :class:`Orthographic`: ``r = f g(theta)``, the circle of ``fov`` fills the width;
- :class:`KannalaBrandt`: OpenCV's ``cv2.fisheye`` model (K, D = k1..k4);
- :class:`Scaramuzza`: OCamCalib's omnidirectional polynomial;
- :class:`BlenderPolynomial`: Cycles' fisheye lens polynomial;
- :class:`Pinhole`: the rectified target (16 mm on a 36 mm sensor by default).

:func:`parse_lens` reads the lens grammar of ``jdr map --lens`` and
``jdr render --lens``; :func:`read_calibration` reads OpenCV, Kalibr and
OCamCalib files; :func:`write_opencv_yaml` writes what OpenCV reads back.
"""

from ._base import Lens, RadialLens
from ._files import LENS_GRAMMAR, lens_from_dict, parse_lens, parse_size, read_calibration, write_opencv_yaml
from .blender import BlenderPolynomial, fit_blender_polynomial
from .classical import (
           CLASSICAL_MODELS,
           ClassicalFisheye,
           Equidistant,
           EquidistantFisheye,
           Equisolid,
           Orthographic,
           Stereographic,
)
from .kannala2006 import KannalaBrandt
from .pinhole import Pinhole
from .scaramuzza2006 import Scaramuzza

__all__ = ["Lens", "RadialLens", "ClassicalFisheye", "Equidistant", "Equisolid", "Stereographic", "Orthographic",
           "EquidistantFisheye", "KannalaBrandt", "Scaramuzza", "BlenderPolynomial", "Pinhole", "CLASSICAL_MODELS",
           "fit_blender_polynomial", "parse_lens", "parse_size", "read_calibration", "write_opencv_yaml",
           "lens_from_dict", "LENS_GRAMMAR"]
