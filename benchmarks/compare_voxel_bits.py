"""The voxel means and models of this tree against those of a git ref, bit for bit.

    python benchmarks/compare_voxel_bits.py --against 3fc1258

Each tree runs in a fresh process (the ref's package from ``git archive``, as in
``bench_cold_start.py``, with an empty numba cache) and computes, for every shared
frame (TUM fr1/xyz, ICL-NUIM, Redwood; ../shared/data or $IHGMM_DATA):
``DepthMapTransformer.transform`` without and with a rigid pose, of the uint16
image and of it as float64, at voxel sizes 0.1, 0.05 and 0.001 m (and 2 m, whose
keys take the face test instead of exact quotients), with pixel strides 1 and 2;
``voxel_filter`` of the dense synthetic scenes (seeds 0-2) at 0.1 and 0.05 m; and
``IHGaussianMixture().fit`` of each frame's default transform (weights, means,
covariances). The outputs are compared as bytes (signed zeros included); the
script prints the count of equal cases and exits with status 1 on any difference.
"""

import argparse
import itertools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SIZES = (0.1, 0.05, 0.001, 2.0)
STRIDES = (1, 2)
DENSE = ((0, 1, 2), (0.1, 0.05))
# a rigid camera-to-world pose: turned about z and x, moved 1-2 m
_C, _S = np.cos(0.3), np.sin(0.3)
POSE = np.array(
    [
        [_C, -_S, 0.0, 1.2],
        [_S * 0.8, _C * 0.8, -0.6, -0.4],
        [_S * 0.6, _C * 0.6, 0.8, 1.9],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


def outputs(data):
    """Every case's output array, by case name (run inside the child)."""
    from _common import shared_sets

    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.datasets import make_dense_cloud
    from sklearn_ihgmm.depth import DepthMapTransformer, voxel_filter
    from sklearn_ihgmm.io import read_depth_png

    out = {}
    for key, camera, paths in shared_sets(data):
        for path in paths:
            image = read_depth_png(path)
            for pose, dtype, size, stride in itertools.product(
                (None, POSE), (np.uint16, np.float64), SIZES, STRIDES
            ):
                depth = image.astype(dtype)
                transformer = DepthMapTransformer(
                    **camera, voxel_size=size, pose=pose, pixel_stride=stride
                )
                name = f"{key}/{path.name}/{'pose' if pose is not None else 'camera'}"
                out[f"{name}/{np.dtype(dtype).name}/{size}/{stride}"] = transformer.fit_transform(
                    depth
                )
            gmm = IHGaussianMixture().fit(DepthMapTransformer(**camera).fit_transform(image))
            for attr in ("weights_", "means_", "covariances_"):
                out[f"{key}/{path.name}/fit/{attr}"] = getattr(gmm, attr)
    seeds, sizes = DENSE
    for seed in seeds:
        cloud = make_dense_cloud(seed=seed)
        for size in sizes:
            out[f"dense/{seed}/{size}"] = voxel_filter(cloud, size)
    return out


def run_tree(tree, into):
    """``outputs`` of the package below ``tree``, computed in a fresh process, loaded."""
    cache = tempfile.mkdtemp(prefix="numba-")
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
    subprocess.run([sys.executable, __file__, "--child", str(into)], env=env, check=True)
    with np.load(into) as arrays:
        return {name: arrays[name] for name in arrays.files}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", help="git ref of the reference tree (required)")
    parser.add_argument("--child", help=argparse.SUPPRESS)  # where a child writes its outputs
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    from _common import shared_data

    data = shared_data()
    if args.child:
        np.savez(args.child, **outputs(data))
        return
    if not args.against:
        parser.error("--against REF is required")
    if data is None:
        sys.exit("no shared data (../shared/data or $IHGMM_DATA): nothing to compare")
    from bench_cold_start import tree_at

    with tempfile.TemporaryDirectory() as tmp:
        reference = run_tree(tree_at(args.against, Path(tmp) / "ref"), Path(tmp) / "ref.npz")
        ours = run_tree(ROOT, Path(tmp) / "ours.npz")
    assert reference.keys() == ours.keys()
    differ = [
        name
        for name in reference
        if reference[name].dtype != ours[name].dtype
        or reference[name].shape != ours[name].shape
        or reference[name].tobytes() != ours[name].tobytes()
    ]
    fits = sum(name.endswith("/fit/means_") for name in reference)
    print(
        f"{len(reference) - len(differ)} of {len(reference)} arrays bit for bit equal to "
        f"{args.against}'s ({len(reference) - 3 * fits} voxel filters, {fits} fitted models)"
    )
    for name in differ:
        print("  differs:", name)
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
