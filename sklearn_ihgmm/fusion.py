"""The map's public names at their first import path (:mod:`sklearn_ihgmm.maps`).

The global map, :class:`~sklearn_ihgmm.GaussianMixtureMap`, and the functions of its
merges live in :mod:`sklearn_ihgmm.maps`, where they are documented. This module
names the same objects, so that code written as ``from sklearn_ihgmm.fusion import
GaussianMixtureMap`` keeps working.

Examples
--------
>>> from sklearn_ihgmm import fusion, maps
>>> fusion.GaussianMixtureMap is maps.GaussianMixtureMap
True
"""

from .maps import (
    GaussianMixtureMap,
    context_prefers_merge,
    criterion_prefers_merge,
    gaussian_distance,
    merge_moments,
    surface_weights,
)

__all__ = [
    "GaussianMixtureMap",
    "context_prefers_merge",
    "criterion_prefers_merge",
    "gaussian_distance",
    "merge_moments",
    "surface_weights",
]
