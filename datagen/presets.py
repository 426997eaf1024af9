"""The dataset presets of ``jdr render --preset``: which scenes, how many poses and boards, how rendered.

A preset is a description, not a run: :mod:`datagen.dataset` resolves it with the
command's options into a :class:`datagen.dataset.RenderPlan` and renders that.
"""

from __future__ import annotations

from dataclasses import dataclass

from jdr import maps

from .render import RenderSettings

__all__ = ["Preset", "PRESETS", "MAX_SIZE", "frames_of"]

#: The largest ``--size`` rendered without ``--allow-large`` (:data:`jdr.maps.MAX_SIZE`).
MAX_SIZE = maps.MAX_SIZE


@dataclass(frozen=True)
class Preset:
    """What a preset renders.

    Attributes
    ----------
    scenes : tuple of str
        Scene names of :mod:`blender_scenes`.
    frames : int or dict
        Poses per scene: one number, or ``{scene: poses}``.
    boards : int
        Chessboard views for the calibration.
    render : RenderSettings
        Frame, samples, denoising.
    lens : str or None
        A :func:`jdr.cameras.parse_lens` spec; None: Blender's equidistant fisheye.
    """

    scenes: tuple[str, ...]
    frames: int | dict
    boards: int
    render: RenderSettings
    lens: str | None = None


# Samples: with OIDN denoising, two renders of one view with different seeds differ by 45-52 dB
# PSNR, far below the sigma = 5 noise (34 dB): benchmark/studies/render_noise.py measures it.
# Chessboards: 64 samples without OIDN (jdr 0.2): results/calibration_linear_corners_spp64.csv
# shows the calibrated map within 0.012-0.021 px of the exact one at 512 px (docs/guide/datasets.md).
PRESETS = {
    # CI: seconds. Two scenes, one pose each, a dozen boards.
    "tiny": Preset(("box", "teddy"), 1, 12, RenderSettings(size=256, samples=4, board_samples=4)),
    # make demo: a few minutes on 2 cores.
    "default": Preset(("box", "chair", "skull", "teddy", "gallery"), 2, 40,
                      RenderSettings(size=256, samples=64, board_samples=64, denoise=True,
                                     board_denoise=False)),
    # Like the thesis: 4+ scenes, 140 pairs, 150 boards, 512 px.
    "paper": Preset(("box", "chair", "skull", "teddy", "room", "street", "gallery"), 20, 150,
                    RenderSettings(size=512, samples=32, board_samples=64, denoise=True,
                                   board_denoise=False)),
    # Like the thesis's Multi-FoV experiment (Table 5.1): room and an urban canyon, 5 and 25 poses,
    # a 4:3 frame and a lens that is not equidistant (equisolid, 180 deg, exact in Blender).
    "multifov": Preset(("room", "city"), {"room": 5, "city": 25}, 60,
                       RenderSettings(size=640, height=480, samples=32, board_samples=64, denoise=True,
                                      board_denoise=False),
                       lens="equisolid"),
    # Training data: every view a fresh random scene (blender_scenes.random_spec), no chessboards (the exact map
    # of the rendered lens is written instead; with --lens-random one per view). 8 samples with OIDN and the fast
    # light paths: benchmark/studies/train_throughput.py measures what that costs and gives.
    "train": Preset(("random",), 1000, 0, RenderSettings(size=256, samples=8, denoise=True, fast=True)),
}


def frames_of(frames: int | dict, scene: str) -> int:
    """The number of poses of ``scene``: ``frames`` itself, or its entry for the scene."""
    return int(frames[scene]) if isinstance(frames, dict) else int(frames)
