"""Where the voxel kernel's time goes on this CPU: its steps timed in isolation.

    python benchmarks/bench_voxel_steps.py [--rounds 3]

Per TUM frame (uint16, no pose, 0.1 m voxels, one thread) the best of 7 calls of
each row, all rows interleaved, ``--rounds`` times over the frames; medians, and
the medians of the per-frame ratios to the plain voxel kernel of
``speed_of_light.py``. The step rows run the kernel's own inlined steps over
every image row, each row adding one step: reading the depths, the
back-projection, the voxel keys (with each of the two index conversions of
``_voxel_index``). The kernel rows are the whole kernel with each conversion:
the one this CPU compiles (``PACKED_INT64_CONVERSION``) and the other, compiled
from ``voxel.py`` with that one constant flipped (as in
``tests/test_voxel_variants.py``). The difference of the whole kernel and the
keys row is the run loop, the hash table and the sorted means.
"""

from _common import TUM, best_ms, cpu_model, shared_data, tum_depths  # noqa: I001

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import inspect  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from sklearn_ihgmm._kernels import voxel  # noqa: E402
from sklearn_ihgmm.depth import DepthMapTransformer  # noqa: E402

import speed_of_light as sol  # noqa: E402

SELECTION = 'PACKED_INT64_CONVERSION = target_has("avx512dq")'


def other_variant(folder):
    """voxel.py compiled with the other index conversion."""
    source = inspect.getsource(voxel)
    flipped = f"PACKED_INT64_CONVERSION = {not voxel.PACKED_INT64_CONVERSION}"
    path = Path(folder) / "voxel_variant.py"
    path.write_text(source.replace(SELECTION, flipped))
    spec = importlib.util.spec_from_file_location("sklearn_ihgmm._kernels.voxel_variant", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def steps_of(module):
    """A kernel that runs ``module``'s steps up to ``stage`` over every image row."""
    row_depths, rays, keys = module._row_depths, module._rays, module._keys_by_quotient

    @njit
    def steps(depth, fx, fy, cx, cy, scale, inv_scale, size, stage):
        h, w = depth.shape
        xf, yf, col, row = rays(h, w, fx, fy, cx, cy, np.eye(4), 1)
        bx, by, bz = np.empty(w), np.empty(w), np.empty(w)
        rkeys = np.empty(w, np.int64)
        rkeys[:] = 0
        inv = 1.0 / size
        seen = 0.0  # reads each step's output, so that none is optimised away
        for v in range(h):
            row_depths(depth, v, scale, inv_scale, 0.0, np.inf, bz)
            if stage >= 2:  # as the kernel's back-projection without a pose
                yv = yf[v]
                for u in range(w):
                    bx[u] = xf[u] * bz[u]
                    by[u] = yv * bz[u]
            if stage >= 3:
                keys(bx, by, bz, w, size, inv, rkeys)
            seen += bz[v % w] + bx[(3 * v) % w] + rkeys[(7 * v) % w]
        return seen

    return steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    data = shared_data()
    if data is None:
        print("no shared data: nothing to time")
        return
    depths = tum_depths(data)
    camera = (TUM["fx"], TUM["fy"], TUM["cx"], TUM["cy"], TUM["depth_scale"])
    inv_scale = voxel.uint16_reciprocal(TUM["depth_scale"])
    transformer = DepthMapTransformer(**TUM).fit(depths[0])
    with tempfile.TemporaryDirectory() as folder:
        other = other_variant(folder)
        name = {True: "float to int64 conversion", False: "index from the float's bits"}
        host, flipped = voxel.PACKED_INT64_CONVERSION, other.PACKED_INT64_CONVERSION

        def kernel(module):
            return lambda d: module.depth_voxel_means(
                d, *camera, 0.0, np.inf, np.eye(4), False, 0.1, inv_scale, np.int64(1)
            )

        def stage(module, k):
            steps = steps_of(module)
            return lambda d: steps(d, *camera, inv_scale, 0.1, k)

        rows = {
            "plain voxel kernel": lambda d: sol.plain_voxel_means(d, *camera, 0.1),
            "transform": transformer.transform,
            f"kernel, {name[host]} (this CPU's)": kernel(voxel),
            f"kernel, {name[flipped]}": kernel(other),
            "read the depths": stage(voxel, 1),
            "+ back-projection": stage(voxel, 2),
            f"+ keys, {name[host]}": stage(voxel, 3),
            f"+ keys, {name[flipped]}": stage(other, 3),
        }
        for fn in rows.values():  # compile and warm up
            fn(depths[0])
        print(f"{cpu_model()}; load average at the start {os.getloadavg()}")
        times = {label: [] for label in rows}
        for _ in range(args.rounds):
            for depth in depths:
                for label, fn in rows.items():
                    times[label].append(best_ms(lambda: fn(depth), 7))
    plain = np.array(times["plain voxel kernel"])
    print(f"TUM fr1/xyz, {len(depths)} frames x {args.rounds} rounds, best of 7, medians:")
    for label, values in times.items():
        ratio = np.median(np.array(values) / plain)
        print(f"  {label:<50}{np.median(values):7.3f} ms  {ratio:5.2f} x plain")
    print(f"load average at the end {os.getloadavg()}")


if __name__ == "__main__":
    main()
