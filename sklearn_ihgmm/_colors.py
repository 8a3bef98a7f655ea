"""Colours shared by the pictures and meshes: viridis and distinct hues, no matplotlib.

A leaf module: it imports numpy only.
"""

import colorsys

import numpy as np

__all__ = ["distinct_colors", "viridis"]

#: matplotlib's viridis at 17 even stops (interpolated linearly between them: within
#: 0.01 of the 256-entry table).
_VIRIDIS = np.array(
    [
        [0.267, 0.0049, 0.3294],
        [0.2823, 0.095, 0.4173],
        [0.2788, 0.1755, 0.4834],
        [0.259, 0.2515, 0.5247],
        [0.2297, 0.3224, 0.5457],
        [0.1994, 0.3876, 0.5546],
        [0.1727, 0.4488, 0.5579],
        [0.149, 0.5081, 0.5572],
        [0.1276, 0.5669, 0.5506],
        [0.1206, 0.6258, 0.5335],
        [0.1579, 0.6838, 0.5017],
        [0.2461, 0.7389, 0.452],
        [0.3692, 0.7889, 0.3829],
        [0.516, 0.8312, 0.2943],
        [0.6785, 0.8637, 0.1895],
        [0.8456, 0.8873, 0.0997],
        [0.9932, 0.9062, 0.1439],
    ]
)
_GOLDEN = 0.618033988749895


def viridis(values):
    """viridis of ``values`` over their range (lowest purple, highest yellow), RGB in [0, 1].

    All values equal: the middle of the map.
    """
    v = np.asarray(values, dtype=np.float64)
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 0.0)
    t = (v - lo) / (hi - lo) if hi > lo else np.full(v.shape, 0.5)
    x = t * (len(_VIRIDIS) - 1)
    stops = np.arange(len(_VIRIDIS))
    return np.stack([np.interp(x, stops, _VIRIDIS[:, c]) for c in range(3)], axis=-1)


def distinct_colors(k, saturation=0.65):
    """``k`` distinct RGB colours in [0, 1]: hues spread by the golden ratio."""
    hues = (np.arange(k) * _GOLDEN) % 1.0
    return np.array([colorsys.hsv_to_rgb(h, saturation, 0.95) for h in hues]).reshape(k, 3)
