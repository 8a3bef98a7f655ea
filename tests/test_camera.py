"""Camera intrinsics and presets."""

import dataclasses
import math

import numpy as np
import pytest

from sklearn_ihgmm.camera import PRESETS, Intrinsics

EXPECTED = {
    "tum_fr1": (517.3, 516.5, 318.6, 255.3, 5000),
    "tum_fr2": (520.9, 521.0, 325.1, 249.7, 5000),
    "tum_fr3": (535.4, 539.2, 320.1, 247.6, 5000),
    "kinect": (525.0, 525.0, 319.5, 239.5, 1000),
    "icl_nuim": (481.2, 480.0, 319.5, 239.5, 5000),
    "redwood": (525, 525, 319.5, 239.5, 1000),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_presets_hold_the_published_values(name):
    cam = Intrinsics.preset(name)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.depth_scale) == EXPECTED[name]
    assert PRESETS[name] is cam
    assert all(isinstance(getattr(cam, f.name), float) for f in dataclasses.fields(cam))


def test_presets_cover_exactly_the_documented_names():
    assert set(PRESETS) == set(EXPECTED)


def test_preset_names_are_case_insensitive():
    assert Intrinsics.preset(" TUM_FR1 ") == PRESETS["tum_fr1"]


def test_unknown_preset_lists_the_known_names():
    with pytest.raises(ValueError, match=r"Unknown camera preset 'tum_fr9'.*icl_nuim.*tum_fr1"):
        Intrinsics.preset("tum_fr9")


def test_intrinsics_are_frozen_and_hashable():
    cam = Intrinsics(500, 500.0, 320, 240)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.fx = 1.0
    assert cam == Intrinsics(500.0, 500.0, 320.0, 240.0, 1000.0)
    assert hash(cam) == hash(Intrinsics(500.0, 500.0, 320.0, 240.0, 1000.0))


def test_numpy_scalars_are_accepted_and_stored_as_float():
    cam = Intrinsics(np.float32(500.5), np.int64(500), 0, -3.5, np.float64(5000))
    assert cam.fx == 500.5 and type(cam.fx) is float and cam.fy == 500.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fx=0.0), r"Intrinsics.fx must be positive \(a focal length in pixels\), got 0.0"),
        (dict(fy=-525.0), r"Intrinsics.fy must be positive"),
        (dict(depth_scale=0), r"Intrinsics.depth_scale must be positive \(the number of stored"),
        (dict(fx=math.inf), r"Intrinsics.fx must be finite, got inf"),
        (dict(cx=math.nan), r"Intrinsics.cx must be finite, got nan"),
        (dict(cy=-math.inf), r"Intrinsics.cy must be finite"),
    ],
)
def test_invalid_values_raise_value_errors(kwargs, match):
    params = dict(fx=525.0, fy=525.0, cx=319.5, cy=239.5, depth_scale=1000.0) | kwargs
    with pytest.raises(ValueError, match=match):
        Intrinsics(**params)


@pytest.mark.parametrize("bad", ["525", None, True, 1 + 2j])
def test_non_numbers_raise_type_errors(bad):
    with pytest.raises(TypeError, match=r"Intrinsics.fx must be a real number"):
        Intrinsics(bad, 525.0, 319.5, 239.5)


def test_negative_principal_point_is_allowed():
    assert Intrinsics(525.0, 525.0, -10.0, -20.0).cx == -10.0


def test_coerce_accepts_instances_and_preset_names():
    from sklearn_ihgmm.camera import Intrinsics

    kinect = Intrinsics.preset("kinect")
    assert Intrinsics.coerce(kinect) is kinect
    assert Intrinsics.coerce("KINECT") == kinect
    with pytest.raises(TypeError, match="must be an Intrinsics or a preset name, got dict"):
        Intrinsics.coerce({"fx": 1.0})
