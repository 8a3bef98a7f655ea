"""A map's own wire record: every component, its kind and its mass.

The bodies of :meth:`GaussianMixtureMap.to_bytes
<sklearn_ihgmm.maps.GaussianMixtureMap.to_bytes>` and ``from_bytes`` for a map with
free space, over the wire format of :mod:`sklearn_ihgmm._wire`: one version-2 mixture
record of all the components in the map's order, its free-space block a bit per
component, each component's mass in place of its weight.
"""

import numpy as np

from .. import _wire


def encode(masses, means, covariances, free, precision):
    """The record of a map's rows (``free``: True for free space) in ``precision``."""
    largest = float(masses.max())
    if precision == "float16" and largest > float(np.finfo(np.float16).max):
        raise ValueError(
            f"A map with free space stores its masses, and its largest ({largest:.6g}) "
            "exceeds float16's range (65504): use precision='float32' or 'quantized'."
        )
    k, d = means.shape
    body = _wire.encode_components(masses, means, covariances, precision)
    return _wire.pack_record(
        "mixture", body, precision=precision, n_features=d, n_components=k, free=free
    )


def decode(data):
    """``(masses, means, covariances, kinds)`` of a mixture record, its zero-weight
    components left out; ``kinds`` (uint8, 1 for free space) is None without a
    free-space block. Means and covariances C-contiguous."""
    header, body = _wire.unpack_record(data, kind="mixture")
    if header.n_components == 0:
        raise ValueError("Corrupt GMM blob: component count 0 (a map needs one or more).")
    masses, means, covs = _wire.decode_components(
        body, header.n_components, header.n_features, header.precision
    )
    kinds = None if header.free is None else header.free.astype(np.uint8)
    keep = masses > 0  # a zero weight stands for no point, as in add()
    if not keep.all():
        masses, means, covs = masses[keep], means[keep], covs[keep]
        kinds = None if kinds is None else kinds[keep]
    return masses, np.ascontiguousarray(means), np.ascontiguousarray(covs), kinds
