"""Frames of a depth sequence, and camera poses: what every source of frames shares.

:mod:`sklearn_ihgmm.io` (PNG, TUM folders) and its ROS bag reader both build
:class:`DepthFrame` objects and poses from quaternions; they import them from here,
below both, and ``sklearn_ihgmm.io`` names them for users.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DepthFrame", "quaternion_to_matrix"]


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One depth image of a sequence.

    Attributes
    ----------
    timestamp : float
        Time stamp in seconds (TUM), or the number in the file name.
    depth : ndarray of shape (H, W), dtype uint16
        Stored depth values, unaltered (0 = no measurement); float32 metres
        for a ROS ``32FC1`` image.
    pose : ndarray of shape (4, 4) or None
        Camera-to-world pose with the nearest time stamp, if the folder has
        ground truth (or the bag has ``/tf``).
    path : str
        The image file (for a ROS bag: ``bag:topic#index``).
    camera : Intrinsics or None
        The camera of the frame when its source says (a ROS bag's
        ``CameraInfo``, with the depth scale of its encoding), else None.
    """

    timestamp: float
    depth: np.ndarray
    pose: np.ndarray | None
    path: str
    camera: object = None

    def __repr__(self):
        pose = "None" if self.pose is None else "<4x4>"
        return (
            f"DepthFrame(timestamp={self.timestamp!r}, depth=<{self.depth.dtype} "
            f"{self.depth.shape}>, pose={pose}, path={self.path!r})"
        )


def quaternion_to_matrix(t, q):
    """4x4 homogeneous matrix of a translation and a unit quaternion (qx, qy, qz, qw).

    Parameters
    ----------
    t : array-like of shape (3,)
        Translation.
    q : array-like of shape (4,)
        Rotation quaternion in TUM order (qx, qy, qz, qw); normalised here.

    Returns
    -------
    matrix : ndarray of shape (4, 4), dtype float64
        A rigid transform (finite; rotation part orthonormal, determinant +1).

    Raises
    ------
    ValueError
        If ``t`` is not 3 finite real numbers, or ``q`` not 4 finite real
        numbers that are not all zero.

    Examples
    --------
    >>> from sklearn_ihgmm.io import quaternion_to_matrix
    >>> quaternion_to_matrix([1, 2, 3], [0, 0, 0, 1])
    array([[1., 0., 0., 1.],
           [0., 1., 0., 2.],
           [0., 0., 1., 3.],
           [0., 0., 0., 1.]])
    """
    t = _real_vector(t, 3, "t (translation tx, ty, tz)")
    q = _real_vector(q, 4, "q (quaternion qx, qy, qz, qw)")
    with np.errstate(over="ignore", under="ignore"):
        norm2 = float(q @ q)
    if not 1e-300 < norm2 < 1e300:  # the squares would under- or overflow: rescale first
        top = np.max(np.abs(q))
        if top == 0:
            raise ValueError(
                f"quaternion must be finite and non-zero, got {q.tolist()}; the identity "
                "is [0, 0, 0, 1]."
            )
        q = q / top
    x, y, z, w = q
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = t
    return m


def _real_vector(value, n, name):
    """``value`` as n finite float64 numbers, or a ValueError naming ``name``."""
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iufO":
            raise TypeError(f"dtype {arr.dtype}")
        arr = arr.astype(np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be {n} real numbers, got {value!r:.80} ({exc}).") from None
    if arr.shape != (n,):
        raise ValueError(f"{name} must be {n} real numbers, got shape {arr.shape}: {value!r:.80}.")
    if not np.all(np.isfinite(arr)):
        what = "quaternion" if n == 4 else name
        raise ValueError(
            f"{what} must be finite and non-zero, got {arr.tolist()}."
            if n == 4
            else f"{name} must be finite, got {arr.tolist()}."
        )
    return arr


def _nearest(times, t):
    """Index of the time stamp nearest to t (the earlier one on a tie)."""
    i = int(np.searchsorted(times, t))
    if i == 0:
        return 0
    if i == times.shape[0]:
        return i - 1
    return i - 1 if t - times[i - 1] <= times[i] - t else i
