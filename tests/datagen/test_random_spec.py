"""The train preset's distributions, drawn without Blender: the random scene and the random lens."""

import math

import numpy as np
import pytest

from blender_scenes.random_spec import BUILTIN_IMAGES, LIGHTS, PATTERNS, SHAPES, SKY_PATTERNS, describe
from datagen.lenses import FOV_RANGE, MAX_CENTRE_SHIFT, random_lens
from jdr.cameras import KannalaBrandt, lens_from_dict
from jdr.errors import JdrInputError


def test_a_scene_is_its_generator_state_and_two_draws_differ():
    first = describe(np.random.default_rng([0, 10, 1]))
    assert describe(np.random.default_rng([0, 10, 1])) == first
    assert describe(np.random.default_rng([0, 10, 2])) != first


def test_the_scene_distribution_covers_its_ranges():
    scenes = [describe(np.random.default_rng([7, k])) for k in range(300)]
    counts = [len(s.shapes) for s in scenes]
    assert min(counts) >= 6 and max(counts) <= 24 and len(set(counts)) > 10
    kinds = {shape.kind for s in scenes for shape in s.shapes}
    assert kinds == set(SHAPES)
    patterns = {shape.material.pattern for s in scenes for shape in s.shapes}
    assert patterns == set(PATTERNS) | {"image"}
    images = {shape.material.image for s in scenes for shape in s.shapes if shape.material.image}
    assert images == set(BUILTIN_IMAGES)
    lights = [light for s in scenes for light in s.lights]
    assert {light.kind for light in lights} == set(LIGHTS)
    temperatures = np.array([light.temperature for light in lights])
    assert temperatures.min() >= 2700 and temperatures.max() <= 7500 and np.ptp(temperatures) > 4000
    # power over at least three stops for one kind of light, before the exposure
    area = np.array([light.power for light in lights if light.kind == "AREA"])
    assert math.log2(area.max() / area.min()) >= 3
    assert {s.room is None for s in scenes} == {True, False}
    assert all((s.sky is None) == (s.room is not None) for s in scenes)  # an open ground's sky has a pattern
    assert {s.sky.pattern for s in scenes if s.sky} == set(SKY_PATTERNS)
    # no object around the lens: every object's box stays clear of the camera
    for s in scenes:
        camera = np.array(s.camera[0])
        for shape in s.shapes:
            reach = np.linalg.norm(np.array(shape.location[:2]) - camera[:2])
            assert reach >= 0.3 + 0.9 * max(shape.size) - 1e-9


def test_texture_files_replace_the_builtin_pictures():
    files = ("/data/a.png", "/data/b.jpg")
    scenes = [describe(np.random.default_rng([3, k]), images=files) for k in range(100)]
    used = {shape.material.image for s in scenes for shape in s.shapes if shape.material.image}
    assert used == set(files)


def test_random_lenses_are_realistic_and_reproducible():
    lenses = [random_lens(np.random.default_rng([0, k]), (256, 192)) for k in range(400)]
    assert random_lens(np.random.default_rng([0, 5]), (256, 192)) == lenses[5]
    models = {lens.model for lens in lenses}
    assert models == {"equidistant", "equisolid", "stereographic", "kannala_brandt"}
    for lens in lenses:
        fov = math.degrees(2 * lens.max_theta)
        assert FOV_RANGE[0] - 1e-6 <= fov <= FOV_RANGE[1] + 1e-6
        cx, cy = lens.centre
        assert abs(cx - 127.5) <= MAX_CENTRE_SHIFT * 256 + 1e-9 and abs(cy - 95.5) <= MAX_CENTRE_SHIFT * 256 + 1e-9
        assert lens_from_dict(lens.to_dict()) == lens
        # the image circle: a ray at the field stop lands inside the frame's width, one beyond it nowhere
        theta = lens.max_theta
        x, _ = lens.project(np.array([math.sin(theta - 1e-6), 0.0, math.cos(theta - 1e-6)]))
        assert 0 < float(x) - cx <= 0.5 * 256 + 1e-6
        beyond, _ = lens.project(np.array([math.sin(theta + 0.01), 0.0, math.cos(theta + 0.01)]))
        assert np.isnan(beyond)
    kb = [lens for lens in lenses if isinstance(lens, KannalaBrandt)]
    assert kb and max(np.abs(lens.D).max() for lens in kb) > 0.02


def test_a_kannala_brandt_field_stop_masks_what_lies_beyond_it():
    lens = KannalaBrandt([[60, 0, 63.5], [0, 60, 63.5], [0, 0, 1]], [0.02, -0.01, 0, 0], 128, 128, fov_deg=170)
    rim = lens.unproject(np.array([63.5 + 127.0]), np.array([63.5]))
    assert math.degrees(math.atan2(np.hypot(rim[0, 0], rim[0, 1]), rim[0, 2])) > 85.0
    with pytest.raises(JdrInputError, match="fov"):
        KannalaBrandt([[60, 0, 63.5], [0, 60, 63.5], [0, 0, 1]], [0, 0, 0, 0], 128, 128, fov_deg=400)
    # without a stop the description is a calibration's, as before
    assert "fov_deg" not in KannalaBrandt([[60, 0, 63.5], [0, 60, 63.5], [0, 0, 1]], [0] * 4, 128, 128).to_dict()
