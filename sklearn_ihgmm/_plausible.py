"""Warnings for input that is valid but most likely wrong: the wrong camera for an image.

Two mistakes give a model without any error: intrinsics of another image size
(a 320x240 image with 640x480 intrinsics: the rays fan out twice too wide, and the
cloud is folded into one corner of the view), and the depth scale of another data
set (millimetre PNGs read with TUM's 5000 units per metre: the room shrinks five
times and a few voxels remain). Each gets one ``UserWarning`` naming the likely
cause and the fix.

The thresholds, and why the shared frames (TUM fr1/xyz, ICL-NUIM, Redwood) and
the synthetic scenes never trigger them:

* principal point: a calibrated camera has it within a few per cent of the image
  centre; outside the middle half of the image (so certainly outside the image) it
  is a sign of intrinsics for a larger image. The shared frames have it within 3 %
  of the centre.
* depth scale: the median of the image's positive depths (a sample of about 1,000
  pixels, independent of ``min_depth``/``max_depth``) below 0.1 m or above 20 m is
  implausible for any depth camera. Between 0.1 and 0.4 m or 8 and 20 m it is
  possible (a close-range camera, a long corridor), so it warns there only when the
  other common scale (1000 <-> 5000) would put the median in 0.4 to 8 m, the range
  of indoor RGB-D sequences. The shared frames have medians of 0.8 to 3.1 m.
"""

import warnings

import numpy as np

__all__ = ["warn_if_implausible"]

HARD_RANGE = (0.1, 20.0)  # metres: a median outside is implausible for any depth camera
TYPICAL_RANGE = (0.4, 8.0)  # metres: median depth of indoor RGB-D frames
COMMON_SCALES = (1000.0, 5000.0)  # millimetres; TUM RGB-D and ICL-NUIM
SAMPLE_SIDE = 32  # about 32 x 32 pixels sampled for the median


def warn_if_implausible(depth, fx, fy, cx, cy, depth_scale, stacklevel=4):
    """Warn if the camera does not fit the image (see the module docstring).

    ``depth`` is the whole image as the camera took it (before any pixel stride).
    ``stacklevel`` 4 points at the caller of ``DepthMapTransformer.fit`` (through
    scikit-learn's fit wrapper).
    """
    h, w = depth.shape
    _principal_point(w, h, fx, fy, cx, cy, stacklevel + 1)
    _depth_scale(depth, depth_scale, stacklevel + 1)


def _principal_point(w, h, fx, fy, cx, cy, stacklevel):
    if w < 8 or h < 8:  # thumbnails and test patterns: no judgement
        return
    if 0.25 * w <= cx <= 0.75 * w and 0.25 * h <= cy <= 0.75 * h:
        return
    inside = 0 <= cx <= w and 0 <= cy <= h
    where = "far from the centre of" if inside else "outside"
    guess = ""
    if cx > 0 and cy > 0:
        gw, gh = int(round(2 * cx + 1)), int(round(2 * cy + 1))
        if gw > w or gh > h:
            guess = f" (they look like those of a {gw}x{gh} image)"
    warnings.warn(
        f"The principal point (cx, cy) = ({cx:g}, {cy:g}) lies {where} the {w}x{h} depth "
        f"image: the intrinsics are likely for another image size{guess}. Scale fx, fy, "
        f"cx, cy by the ratio of the image sizes (e.g. halve them for a half-size image), "
        f"or pass this camera's intrinsics (fx={fx:g}, fy={fy:g} given).",
        UserWarning,
        stacklevel=stacklevel,
    )


def _sample_median(depth):
    """Median stored value of the positive, finite pixels of a ~32x32 grid; None if none."""
    h, w = depth.shape
    sample = depth[:: max(1, h // SAMPLE_SIDE), :: max(1, w // SAMPLE_SIDE)]
    values = sample[sample > 0]  # False for NaN
    if values.dtype.kind == "f":
        values = values[np.isfinite(values)]
    if values.size < 16:  # almost empty: nothing to judge
        return None
    return float(np.median(values))


def _depth_scale(depth, scale, stacklevel):
    stored = _sample_median(depth)
    if stored is None:
        return
    median = stored / scale
    lo, hi = HARD_RANGE
    t_lo, t_hi = TYPICAL_RANGE
    if lo <= median <= hi:
        common = [s for s in COMMON_SCALES if np.isclose(scale, s, rtol=1e-9, atol=0)]
        if not common or t_lo <= median <= t_hi:
            return
        other = COMMON_SCALES[1] if common[0] == COMMON_SCALES[0] else COMMON_SCALES[0]
        if not t_lo <= stored / other <= t_hi:
            return  # unusual, but no other common scale does better
        better = other
    else:  # the scale whose median is nearest (in ratio) to 2 m, among the common ones
        better = min((1.0,) + COMMON_SCALES, key=lambda s: abs(np.log(stored / s / 2.0)))
        if not t_lo <= stored / better <= t_hi:
            better = None
    hint = (
        f"; with depth_scale={better:g} it would be {stored / better:.3g} m"
        if better is not None
        else ""
    )
    warnings.warn(
        f"The depth image's median depth is {median:.3g} m with depth_scale={scale:g} "
        f"(stored units per metre), implausible for a depth camera{hint}. The depth scale "
        "is likely that of another data set: pass the one of these images (1000 for "
        "millimetres, as Kinect, RealSense and Redwood store them; 5000 for TUM RGB-D and "
        "ICL-NUIM; 1 for metres), e.g. depth_scale= or the --depth-scale option.",
        UserWarning,
        stacklevel=stacklevel,
    )
