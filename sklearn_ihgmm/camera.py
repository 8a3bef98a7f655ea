"""Pinhole camera intrinsics and the presets of common RGB-D data sets."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

__all__ = ["PRESETS", "CameraInfo", "Intrinsics"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera and the scale of its depth values.

    A pixel at column ``u`` and row ``v`` holding the value ``d`` is the point
    ``z ((u - cx) / fx, (v - cy) / fy, 1)`` with ``z = d / depth_scale`` metres.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels, positive.
    cx, cy : float
        Principal point in pixels (column, row).
    depth_scale : float
        Stored depth units per metre, positive: 5000 for TUM RGB-D and
        ICL-NUIM PNGs, 1000 for millimetre images (Kinect, Redwood), 1 for
        images already in metres.

    Raises
    ------
    TypeError
        If a field is not a real number (e.g. a string, None or a bool).
    ValueError
        If a field is NaN, infinite or beyond float64 (e.g. ``10**400``), or
        if ``fx``, ``fy`` or ``depth_scale`` is not positive.

    See Also
    --------
    sklearn_ihgmm.depth.DepthMapTransformer.from_intrinsics : a transformer for a camera.

    Examples
    --------
    >>> from sklearn_ihgmm.camera import Intrinsics
    >>> cam = Intrinsics.preset("tum_fr1")
    >>> cam.fx, cam.depth_scale
    (517.3, 5000.0)
    >>> Intrinsics(525.0, 525.0, 319.5, 239.5, depth_scale=1000)
    Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, depth_scale=1000.0)
    """

    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float = 1000.0

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy", "depth_scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Real):
                raise TypeError(f"Intrinsics.{name} must be a real number, got {value!r}.")
            try:
                value = float(value)
            except OverflowError:  # an int beyond float64, e.g. 10**400
                raise ValueError(
                    f"Intrinsics.{name} must be finite, got {value!r:.25}... (beyond float64)."
                ) from None
            if not math.isfinite(value):
                raise ValueError(f"Intrinsics.{name} must be finite, got {value!r}.")
            if name in ("fx", "fy", "depth_scale") and value <= 0:
                what = (
                    "a focal length in pixels"
                    if name != "depth_scale"
                    else ("the number of stored depth units per metre (e.g. 1000 or 5000)")
                )
                raise ValueError(f"Intrinsics.{name} must be positive ({what}), got {value!r}.")
            object.__setattr__(self, name, value)  # frozen: store the float once

    @classmethod
    def preset(cls, name):
        """Intrinsics of a named data set or sensor.

        Parameters
        ----------
        name : str
            One of the keys of :data:`PRESETS` (case-insensitive): ``"tum_fr1"``,
            ``"tum_fr2"``, ``"tum_fr3"``, ``"kinect"``, ``"icl_nuim"``, ``"redwood"``.

        Returns
        -------
        intrinsics : Intrinsics

        Raises
        ------
        ValueError
            If the name is unknown; the message lists the known names.
        """
        key = str(name).strip().lower()
        if key not in PRESETS:
            raise ValueError(
                f"Unknown camera preset {name!r}; known presets: {', '.join(sorted(PRESETS))}."
            )
        return PRESETS[key]

    @classmethod
    def coerce(cls, intrinsics):
        """An Intrinsics from an Intrinsics or a preset name.

        Parameters
        ----------
        intrinsics : Intrinsics or str
            The camera, or a key of :data:`PRESETS`.

        Returns
        -------
        intrinsics : Intrinsics

        Raises
        ------
        TypeError
            For anything else.
        """
        if isinstance(intrinsics, str):
            return cls.preset(intrinsics)
        if not isinstance(intrinsics, cls):
            raise TypeError(
                "intrinsics must be an Intrinsics or a preset name, "
                f"got {type(intrinsics).__name__}."
            )
        return intrinsics


#: Intrinsics of common RGB-D data sets, by name. TUM values are those of the
#: RGB camera, to which TUM depth images are registered; ``"kinect"`` is the
#: usual default for an uncalibrated Kinect v1 (millimetre depth).
PRESETS = {
    "tum_fr1": Intrinsics(517.3, 516.5, 318.6, 255.3, 5000),
    "tum_fr2": Intrinsics(520.9, 521.0, 325.1, 249.7, 5000),
    "tum_fr3": Intrinsics(535.4, 539.2, 320.1, 247.6, 5000),
    "kinect": Intrinsics(525.0, 525.0, 319.5, 239.5, 1000),
    "icl_nuim": Intrinsics(481.2, 480.0, 319.5, 239.5, 5000),
    "redwood": Intrinsics(525.0, 525.0, 319.5, 239.5, 1000),
}


#: Pose frames a model's coordinates can be in (:attr:`CameraInfo.frame`).
POSE_FRAMES = ("camera", "world")


@dataclass(frozen=True)
class CameraInfo:
    """The camera a mixture was made with, as a mixture file stores it.

    Like ROS's ``sensor_msgs/CameraInfo``: the intrinsics and the image size,
    plus the frame the model's coordinates are in, so that a receiver can show
    which camera made a file and render it back without being told again
    (``ihgmm info``, ``ihgmm render``).

    Parameters
    ----------
    intrinsics : Intrinsics or str
        The camera, or a preset name (see :data:`PRESETS`).
    width, height : int
        Image size in pixels, 1 to 65535.
    frame : {"camera", "world"}, default="camera"
        ``"camera"``: the model is in this camera's frame (a frame's model; it
        renders at the identity pose). ``"world"``: in a world frame (a fused map).

    Raises
    ------
    TypeError, ValueError
        For a field of the wrong type or out of range, naming it.

    Examples
    --------
    >>> from sklearn_ihgmm.camera import CameraInfo
    >>> CameraInfo("tum_fr1", 640, 480).intrinsics.fx
    517.3
    """

    intrinsics: Intrinsics
    width: int
    height: int
    frame: str = "camera"

    def __post_init__(self):
        object.__setattr__(self, "intrinsics", Intrinsics.coerce(self.intrinsics))
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Integral):
                raise TypeError(f"CameraInfo.{name} must be an integer, got {value!r}.")
            if not 1 <= value <= 65535:
                raise ValueError(f"CameraInfo.{name} must be in [1, 65535] pixels, got {value}.")
            object.__setattr__(self, name, int(value))
        if self.frame not in POSE_FRAMES:
            raise ValueError(f"CameraInfo.frame must be one of {POSE_FRAMES}, got {self.frame!r}.")
