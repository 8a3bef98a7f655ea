"""Random and hostile camera intrinsics and presets.

Each case either returns a valid result (finite float64 arrays of the documented shapes,
checked against independent numpy references) or raises the documented error type
with a message that names the problem; the targeted regression tests pin the leaks
these property tests found (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_camera_inputs.py``.
"""

import numbers

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm.camera import PRESETS, Intrinsics  # noqa: E402

from .depth_strategies import (  # noqa: E402
    EXAMPLES,
    SETTINGS,
    check_message,
    param,
    real,
)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(param, param, param, param, param)
def test_intrinsics_store_finite_floats_or_raise_type_and_value_errors(fx, fy, cx, cy, scale):
    args = (fx, fy, cx, cy, scale)
    expected = None  # the first bad argument decides, in the order of the fields
    for i, a in enumerate(args):
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, numbers.Real):
            expected = TypeError
        elif not real(a) or (i in (0, 1, 4) and not a > 0):
            expected = ValueError
        if expected:
            break
    try:
        cam = Intrinsics(*args)
    except TypeError as exc:
        assert expected is TypeError
        check_message(exc, "must be a real number")
        return
    except ValueError as exc:
        assert expected is ValueError
        check_message(exc, "must be finite", "must be positive")
        return
    assert expected is None
    stored = (cam.fx, cam.fy, cam.cx, cam.cy, cam.depth_scale)
    assert all(type(v) is float and np.isfinite(v) for v in stored)
    assert stored == tuple(float(a) for a in args)
    assert cam.fx > 0 and cam.fy > 0 and cam.depth_scale > 0
    assert Intrinsics.coerce(cam) is cam


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(
        st.sampled_from(sorted(PRESETS)),
        st.text(max_size=10),
        st.sampled_from([" Tum_FR1 ", "KINECT", None, 1, 2.5, b"redwood", ("kinect",)]),
    )
)
def test_presets_and_coerce(name):
    key = str(name).strip().lower()
    try:
        cam = Intrinsics.coerce(name)
    except TypeError as exc:
        assert not isinstance(name, str)
        check_message(exc, "Intrinsics or a preset name")
        return
    except ValueError as exc:
        assert isinstance(name, str) and key not in PRESETS
        check_message(exc, "Unknown camera preset")
        assert all(k in str(exc) for k in PRESETS)  # lists the known names
        return
    assert cam is PRESETS[key]
    assert Intrinsics.preset(name) is cam
