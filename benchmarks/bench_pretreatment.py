"""Pretreatment time per TUM frame: depth image -> voxel-filtered points.

    python benchmarks/bench_pretreatment.py [--repeats 20]

Times, per 640x480 TUM fr1/xyz frame (uint16 as read from the PNG, 0.1 m
voxels), the two-step path ``voxel_filter(depth_to_points(...))`` and the
fused ``DepthMapTransformer.transform``, and prints the median over all frames
and repeats. Single-threaded (BLAS and numba threads set to 1 before numpy is
imported), after a warm-up call that also compiles the kernels. Needs the
shared frames (../shared/data, or IHGMM_DATA).
"""

from _common import TUM, shared_data  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from sklearn_ihgmm.depth import DepthMapTransformer, depth_to_points, voxel_filter  # noqa: E402
from sklearn_ihgmm.io import read_depth_png  # noqa: E402


def median_ms(fn, frames, repeats):
    for depth in frames[:2]:
        fn(depth)  # warm-up (and numba compilation on a cold cache)
    times = []
    for _ in range(repeats):
        for depth in frames:
            t0 = time.perf_counter()
            fn(depth)
            times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    data = shared_data()
    if data is None or not (data / "tum_fr1_xyz").is_dir():
        sys.exit("shared TUM frames not found: set IHGMM_DATA")
    paths = sorted((data / "tum_fr1_xyz" / "depth").glob("*.png"))
    frames = [read_depth_png(p) for p in paths]
    transformer = DepthMapTransformer(**TUM, voxel_size=0.1).fit(frames[0])

    def two_step(depth):
        return voxel_filter(depth_to_points(depth, **TUM), 0.1)

    valid = np.mean([np.count_nonzero(d) for d in frames])
    voxels = np.mean([transformer.transform(d).shape[0] for d in frames])
    print(
        f"{len(frames)} TUM fr1/xyz frames, 640x480 uint16, {valid:.0f} valid pixels "
        f"-> {voxels:.0f} voxels (0.1 m) on average; {args.repeats} repeats, 1 thread"
    )
    two = median_ms(two_step, frames, args.repeats)
    fused = median_ms(transformer.transform, frames, args.repeats)
    print(f"depth_to_points + voxel_filter : {two:6.3f} ms/frame")
    print(f"DepthMapTransformer.transform  : {fused:6.3f} ms/frame (fused)")


if __name__ == "__main__":
    main()
