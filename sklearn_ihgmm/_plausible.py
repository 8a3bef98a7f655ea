"""Warnings for input that is valid but most likely wrong: the wrong camera for an image.

Three mistakes give a model without any error: intrinsics of another image size
(a 320x240 image with 640x480 intrinsics: the rays fan out twice too wide, and the
cloud is folded into one corner of the view), focal lengths that no depth camera
has, and the depth scale of another data set (millimetre PNGs read with TUM's 5000
units per metre: the room shrinks five times and a few voxels remain). Each gets
one :class:`ImplausibleSettingWarning` naming the likely cause and the fix: once per
image for :class:`~sklearn_ihgmm.depth.DepthMapTransformer`, once per sequence
(listing the frames it concerns) for :func:`implausible_settings`, which the
command line runs on all the frames before the long work starts.

The thresholds, and why the shared frames (TUM fr1/xyz, ICL-NUIM, Redwood) and
the synthetic scenes never trigger them:

* principal point: a calibrated camera has it within a few per cent of the image
  centre; outside the middle half of the image (so certainly outside the image) it
  is a sign of intrinsics for a larger image. The shared frames have it within 3 %
  of the centre.
* focal lengths: a field of view outside 15 to 150 degrees on either axis (depth
  cameras span about 45 to 120), or ``fx`` and ``fy`` more than a factor 1.5 apart
  (depth cameras have square pixels to a few per cent). The shared frames have
  fields of view of 58 to 67 degrees and ``fx / fy`` within 0.3 %.
* depth scale: the median of the image's positive depths (a sample of about 1,000
  pixels, independent of ``min_depth``/``max_depth``) below 0.1 m or above 20 m is
  implausible for any depth camera. Between 0.1 and 0.4 m or 8 and 20 m it is
  possible (a close-range camera, a long corridor), so it warns there only when the
  other common scale (1000 <-> 5000) would put the median in 0.4 to 8 m, the range
  of indoor RGB-D sequences. The shared frames have medians of 0.8 to 3.1 m.
* depth scale, when the sensor is known (a preset or the folder's layout names it,
  :data:`SENSORS`): more than 5 % of the valid pixels beyond the sensor's far limit
  or nearer than its near limit. A Kinect-class camera (Kinect v1, PrimeSense,
  Structure Sensor) measures about 0.4 to 8 m, and never returns 10 m or 0.3 m. At
  their right scales the shared Kinect-class frames (TUM, Redwood) have 5th and 95th
  percentiles of 0.65 to 2.96 m; TUM read with 1000 units per metre has 95th
  percentiles up to 14.8 m, Redwood read with 5000 5th percentiles of 0.21 m.
"""

import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "PRESET_SENSORS",
    "SENSORS",
    "ImplausibleSettingWarning",
    "implausible_settings",
    "warn_if_implausible",
    "warn_implausible_settings",
]

HARD_RANGE = (0.1, 20.0)  # metres: a median outside is implausible for any depth camera
TYPICAL_RANGE = (0.4, 8.0)  # metres: median depth of indoor RGB-D frames
COMMON_SCALES = (1000.0, 5000.0)  # millimetres; TUM RGB-D and ICL-NUIM
SAMPLE_SIDE = 32  # about 32 x 32 pixels sampled for the median
FIELD_OF_VIEW = (15.0, 150.0)  # degrees, on either axis
FOCAL_RATIO = 1.5  # largest fx / fy (or fy / fx)
OUTSIDE_SHARE = 5  # per cent of the valid pixels beyond a sensor's range that warn


class ImplausibleSettingWarning(UserWarning):
    """A camera setting that is valid but most likely not the images' (see the module)."""


@dataclass(frozen=True)
class Sensor:
    """A depth camera's name and the depths (metres) it can return."""

    name: str
    near: float
    far: float


#: Depth cameras with a known range, by the key the presets and folder layouts use.
SENSORS = {
    "kinect_v1": Sensor("Kinect v1", 0.3, 10.0),
    "primesense": Sensor("PrimeSense camera", 0.3, 10.0),
    "structure": Sensor("Structure Sensor", 0.3, 10.0),
}

#: The sensor of each camera preset (:data:`sklearn_ihgmm.camera.PRESETS`); ICL-NUIM
#: is rendered, so no range is known.
PRESET_SENSORS = {
    "tum_fr1": "kinect_v1",
    "tum_fr2": "kinect_v1",
    "tum_fr3": "kinect_v1",
    "kinect": "kinect_v1",
    "redwood": "primesense",
}


def warn_if_implausible(depth, fx, fy, cx, cy, depth_scale, stacklevel=4):
    """Warn if the camera does not fit the image (see the module docstring).

    ``depth`` is the whole image as the camera took it (before any pixel stride).
    ``stacklevel`` 4 points at the caller of ``DepthMapTransformer.fit`` (through
    scikit-learn's fit wrapper).
    """
    for message in implausible_settings([depth], (fx, fy, cx, cy, depth_scale)):
        warnings.warn(message, ImplausibleSettingWarning, stacklevel=stacklevel)


def warn_implausible_settings(frames, camera, sensor=None, stacklevel=2):
    """Warn once per implausible setting of a sequence of ``DepthFrame`` objects.

    The messages are :func:`implausible_settings`'s, naming the frames' files.
    Returns the number of warnings given.
    """
    names = [getattr(f, "path", None) or f"frame {i}" for i, f in enumerate(frames)]
    messages = implausible_settings([f.depth for f in frames], camera, sensor, names)
    for message in messages:
        warnings.warn(message, ImplausibleSettingWarning, stacklevel=stacklevel + 1)
    return len(messages)


def implausible_settings(depths, camera, sensor=None, names=None):
    """One message per implausible setting of a sequence, naming the frames it concerns.

    Parameters
    ----------
    depths : sequence of ndarray of shape (H, W)
        The stored depth images (uint16 or float).
    camera : Intrinsics or tuple
        The camera (``fx, fy, cx, cy, depth_scale``).
    sensor : str or None
        A key of :data:`SENSORS`: also check the depths against its range.
    names : sequence of str or None
        The frames' files, to name them in the messages.

    Returns
    -------
    messages : list of str
        Empty when every setting is plausible.
    """
    fx, fy, cx, cy, scale = (
        camera
        if isinstance(camera, tuple)
        else (camera.fx, camera.fy, camera.cx, camera.cy, camera.depth_scale)
    )
    n = len(depths)
    messages = []
    shapes = {}
    for i, depth in enumerate(depths):
        shapes.setdefault(np.shape(depth), []).append(i)
    for (h, w), frames in shapes.items():
        for message in (_principal_point(w, h, fx, fy, cx, cy), _focal_lengths(w, h, fx, fy)):
            if message:
                messages.append(message + _which(frames, n, names))
    stats = [_sample_stats(depth) for depth in depths]
    # one message for the depth scale: the sensor's range when known, else the median rule
    by_range = [] if sensor is None else _sensor_range(stats, scale, SENSORS[sensor], n, names)
    return messages + (by_range or _depth_scale(stats, scale, n, names))


def _which(frames, n, names):
    """`` (frames 0-3, 7: 5 of 30, the first depth/1.png)``; nothing for a single image."""
    if n == 1 and not names:
        return ""
    runs, start = [], frames[0]
    for a, b in zip(frames, frames[1:] + [None]):
        if b != a + 1:
            runs.append(f"{start}" if start == a else f"{start}-{a}")
            start = b
    shown = ", ".join(runs[:6]) + (", ..." if len(runs) > 6 else "")
    first = f", the first {names[frames[0]]}" if names else ""
    return f" (frame{'s' * (len(frames) > 1)} {shown}: {len(frames)} of {n}{first})"


def _principal_point(w, h, fx, fy, cx, cy):
    if w < 8 or h < 8:  # thumbnails and test patterns: no judgement
        return None
    if 0.25 * w <= cx <= 0.75 * w and 0.25 * h <= cy <= 0.75 * h:
        return None
    inside = 0 <= cx <= w and 0 <= cy <= h
    where = "far from the centre of" if inside else "outside"
    guess = ""
    if cx > 0 and cy > 0:
        gw, gh = int(round(2 * cx + 1)), int(round(2 * cy + 1))
        if gw > w or gh > h:
            guess = f" (they look like those of a {gw}x{gh} image)"
    return (
        f"The principal point (cx, cy) = ({cx:g}, {cy:g}) lies {where} the {w}x{h} depth "
        f"image: the intrinsics are likely for another image size{guess}. Scale fx, fy, "
        f"cx, cy by the ratio of the image sizes (e.g. halve them for a half-size image), "
        f"or pass this camera's intrinsics (fx={fx:g}, fy={fy:g} given)."
    )


def _focal_lengths(w, h, fx, fy):
    if w < 8 or h < 8:
        return None
    fov_x = np.degrees(2 * np.arctan(w / (2 * fx)))
    fov_y = np.degrees(2 * np.arctan(h / (2 * fy)))
    lo, hi = FIELD_OF_VIEW
    if lo <= fov_x <= hi and lo <= fov_y <= hi and max(fx / fy, fy / fx) <= FOCAL_RATIO:
        return None
    return (
        f"The focal lengths fx={fx:g}, fy={fy:g} give the {w}x{h} depth image a field of "
        f"view of {fov_x:.0f} x {fov_y:.0f} degrees, which no depth camera has (they span "
        f"about 45 to 120 degrees, with fx close to fy): the focal lengths are likely in "
        "other units or for another image size, or fx, fy, cx, cy are given in another "
        "order. Pass the camera's focal lengths in pixels of this image."
    )


def _sample_stats(depth):
    """(5th percentile, median, 95th percentile) stored value of the positive, finite
    pixels of a ~32x32 grid; None if almost none."""
    depth = np.asarray(depth)
    h, w = depth.shape
    sample = depth[:: max(1, h // SAMPLE_SIDE), :: max(1, w // SAMPLE_SIDE)]
    values = sample[sample > 0]  # False for NaN
    if values.dtype.kind == "f":
        values = values[np.isfinite(values)]
    if values.size < 16:  # almost empty: nothing to judge
        return None
    return tuple(float(v) for v in np.percentile(values, [OUTSIDE_SHARE, 50, 100 - OUTSIDE_SHARE]))


def _better_scale(stored, scale, fits):
    """The common scale (or 1) that makes ``fits(metres)`` true for every value of
    ``stored``, the one nearest a 2 m median first; None if none does."""
    candidates = sorted(
        (s for s in (1.0,) + COMMON_SCALES if s != scale),
        key=lambda s: abs(np.log(np.median(stored) / s / 2.0)),
    )
    return next((s for s in candidates if all(fits(v / s) for v in stored)), None)


def _metres(lo, hi):
    return f"{lo:.3g} m" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g} m"


def _depth_scale(stats, scale, n, names):
    """The median rule (module docstring), for every frame; one message for all."""
    lo, hi = HARD_RANGE
    t_lo, t_hi = TYPICAL_RANGE
    common = [s for s in COMMON_SCALES if np.isclose(scale, s, rtol=1e-9, atol=0)]
    frames = []
    for i, stat in enumerate(stats):
        if stat is None:
            continue
        median = stat[1] / scale
        if lo <= median <= hi:
            if not common or t_lo <= median <= t_hi:
                continue
            other = COMMON_SCALES[1] if common[0] == COMMON_SCALES[0] else COMMON_SCALES[0]
            if not t_lo <= stat[1] / other <= t_hi:
                continue  # unusual, but no other common scale does better
        frames.append(i)
    if not frames:
        return []
    stored = [stats[i][1] for i in frames]
    better = _better_scale(stored, scale, lambda m: t_lo <= m <= t_hi)
    hint = (
        f"; with depth_scale={better:g} it would be "
        f"{_metres(min(stored) / better, max(stored) / better)}"
        if better is not None
        else ""
    )
    return [
        f"The depth image's median depth is {_metres(min(stored) / scale, max(stored) / scale)} "
        f"with depth_scale={scale:g} (stored units per metre), implausible for a depth "
        f"camera{hint}. The depth scale is likely that of another data set: pass the one of "
        "these images (1000 for millimetres, as Kinect, RealSense and Redwood store them; "
        "5000 for TUM RGB-D and ICL-NUIM; 1 for metres), e.g. depth_scale= or the "
        f"--depth-scale option.{_which(frames, n, names)}"
    ]


def _sensor_range(stats, scale, sensor, n, names):
    """Depths beyond or nearer than the sensor can measure: one message each."""
    messages = []
    for side, index, outside in (
        ("beyond", 2, lambda m: m > sensor.far),
        ("nearer than", 0, lambda m: m < sensor.near),
    ):
        frames = [i for i, s in enumerate(stats) if s is not None and outside(s[index] / scale)]
        if not frames:
            continue
        stored = [stats[i][index] for i in frames]
        limit = sensor.far if index == 2 else sensor.near
        better = _better_scale(
            [stats[i][j] for i in frames for j in (0, 2)],
            scale,
            lambda m: sensor.near <= m <= sensor.far,
        )
        hint = f" With depth_scale={better:g} they would be within it." if better else ""
        share = f"the {'farthest' if index == 2 else 'nearest'} {OUTSIDE_SHARE} %"
        at = _metres(min(stored) / scale, max(stored) / scale)
        messages.append(
            f"With depth_scale={scale:g} (stored units per metre) {share} of the valid "
            f"pixels lie {side} {limit:g} m (at {at}), where a {sensor.name} measures "
            f"nothing: the depth scale is likely that of another data set.{hint} Pass the "
            f"one of these images (--depth-scale, depth_scale=).{_which(frames, n, names)}"
        )
    return messages
