"""Resource limits: time and peak memory of big depth images and point clouds.

    python benchmarks/bench_limits.py            # every figure, ~1.5 min on 2 cores
    python benchmarks/bench_limits.py --quick    # 4K image and 1e6 points only, ~15 s

Every case runs in a fresh Python process (so one case's memory does not hide
another's) after a small warm-up fit there (numba cache loaded). "peak MB" is the
growth of the process's peak resident memory (``VmHWM`` of /proc/self/status, reset
through /proc/self/clear_refs before the measured step) above its resident memory
at that point: what the measured step itself needs, input excluded. Linux only.
No data needed: the images are the built-in synthetic room (rendered) or an
analytic box room, the clouds points on the room's surfaces with 1 cm noise.
The figures are quoted in docs/limits.rst.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

BUDGET = 1e9  # bytes: "what fits in 1 GB"


# ---------------------------------------------------------------- in the child
def _status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"no {key} in /proc/self/status")


class Peak:
    """Peak resident memory growth of a block, in bytes (``with Peak() as p: ...; p.bytes``)."""

    def __enter__(self):
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM to the current VmRSS
        self.base = _status("VmRSS")
        self.start = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.start
        self.bytes = _status("VmHWM") - self.base


def box_room_depth(width, height, *, room=(6.0, 5.0, 3.0), seed=0, depth_scale=1000.0):
    """uint16 depth image of a camera inside an empty box room (analytic, any size).

    The camera stands at (2, 1.5, 1.4) looking along the room's diagonal, 60 degrees
    horizontal field of view; 3 mm of Gaussian noise.
    """
    fx = fy = width / (2 * np.tan(np.radians(30)))
    cx, cy = (width - 1) / 2, (height - 1) / 2
    yaw = np.radians(35.0)
    # camera axes in the world (z up): x right, y down, z forward
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    origin = np.array([2.0, 1.5, 1.4])
    u = (np.arange(width) - cx) / fx
    v = (np.arange(height) - cy) / fy
    z = np.full((height, width), np.inf)
    for a in range(3):  # depth along the optical axis to each pair of walls
        da = fwd[a] + u[None, :] * right[a] + v[:, None] * down[a]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(da > 0, (room[a] - origin[a]) / da, -origin[a] / da)
        t[~(t > 0)] = np.inf
        np.minimum(z, t, out=z)
    z += np.random.default_rng(seed).normal(0.0, 0.003, z.shape)
    depth = np.clip(np.rint(z * depth_scale), 0, 65535).astype(np.uint16)
    return depth, (fx, fy, cx, cy, depth_scale)


def room_cloud(n, seed=0):
    from sklearn_ihgmm.datasets import make_scene_points

    rng = np.random.default_rng(seed)
    return make_scene_points(n, seed=seed) + rng.normal(0.0, 0.01, (n, 3))


def case_image(kind, width, height):
    from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture

    if kind == "rendered":
        from sklearn_ihgmm.datasets import make_depth_sequence

        seq = make_depth_sequence(1, width=width, height=height, seed=0)
        depth, camera = seq.depth[0], (seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    else:
        depth, camera = box_room_depth(width, height)
    small, cam_small = box_room_depth(160, 120)
    IHGaussianMixture().fit(DepthMapTransformer(*cam_small).fit_transform(small))  # warm-up
    with Peak() as peak:
        t0 = time.perf_counter()
        points = DepthMapTransformer(*camera).fit_transform(depth)
        t1 = time.perf_counter()
        model = IHGaussianMixture().fit(points)
    return {
        "pixels": depth.size,
        "valid": int(np.count_nonzero(depth)),
        "points": len(points),
        "components": model.n_components_,
        "transform_s": t1 - t0,
        "fit_s": peak.seconds - (t1 - t0),
        "seconds": peak.seconds,
        "peak_bytes": peak.bytes,
    }


def case_cloud(n, voxel):
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.depth import voxel_filter

    P = room_cloud(n)
    IHGaussianMixture().fit(voxel_filter(room_cloud(5000, seed=1), 0.1))  # warm-up
    with Peak() as peak:
        t0 = time.perf_counter()
        X = voxel_filter(P, 0.1) if voxel else P
        t1 = time.perf_counter()
        model = IHGaussianMixture().fit(X)
    return {
        "points_in": n,
        "points": len(X),
        "components": model.n_components_,
        "filter_s": t1 - t0,
        "fit_s": peak.seconds - (t1 - t0),
        "seconds": peak.seconds,
        "peak_bytes": peak.bytes,
    }


def case_voxels(n):
    """voxel_filter of n points that are all in different voxels (a 1e6 m cube)."""
    from sklearn_ihgmm.depth import voxel_filter

    P = np.random.default_rng(0).uniform(0.0, 1e6, (n, 3))
    voxel_filter(P[:1000], 0.1)
    with Peak() as peak:
        X = voxel_filter(P, 0.1)
    return {"points_in": n, "points": len(X), "seconds": peak.seconds, "peak_bytes": peak.bytes}


def case_extents():
    """Two 2,000-point Gaussian blobs (sd 1 m) at growing distances, and wide clouds."""
    import warnings

    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.depth import voxel_filter

    rng = np.random.default_rng(0)
    blob = rng.normal(0.0, 1.0, (2000, 3))
    rows = []
    IHGaussianMixture().fit(voxel_filter(blob, 0.1))  # warm-up: numba cache load

    def trial(label, make):
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                result = make()
                outcome = "ok: " + result
            except ValueError as exc:
                outcome = f"ValueError: {str(exc)[:110]}"
        rows.append({"case": label, "outcome": outcome, "seconds": time.perf_counter() - t})

    for extent in (1e3, 1e6, 1e9, 1e15, 1e100, 1e300):
        P = np.concatenate([blob, blob + extent])
        trial(
            f"two blobs {extent:.0e} m apart: voxel_filter",
            lambda: f"{len(voxel_filter(P, 0.1))} voxels",
        )
        trial(
            f"two blobs {extent:.0e} m apart: fit",
            lambda: f"{IHGaussianMixture().fit(P).n_components_} components",
        )
    U = rng.uniform(0.0, 1e6, (100_000, 3))
    trial(
        "1e5 points uniform in a 1e6 m cube: fit",
        lambda: f"{IHGaussianMixture().fit(U).n_components_} components",
    )
    trial(
        "same, segment_distance=None: fit",
        lambda: f"{IHGaussianMixture(segment_distance=None).fit(U).n_components_} components",
    )
    return {"rows": rows}


CASES = {
    "image": lambda a: case_image(a[0], int(a[1]), int(a[2])),
    "cloud": lambda a: case_cloud(int(float(a[0])), a[1] == "voxel"),
    "voxels": lambda a: case_voxels(int(float(a[0]))),
    "extents": lambda a: case_extents(),
}


# ---------------------------------------------------------------- the parent
def run_case(*args):
    out = subprocess.run(
        [sys.executable, __file__, "--case", *map(str, args)], capture_output=True, text=True
    )
    if out.returncode != 0:
        raise RuntimeError(f"case {args} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def mb(n):
    return f"{n / 1e6:8.1f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4K image and 1e6 points only")
    parser.add_argument("--case", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(CASES[args.case[0]](args.case[1:])))
        return
    if not os.path.exists("/proc/self/clear_refs"):
        sys.exit("bench_limits.py measures peak memory through /proc (Linux only).")
    import sklearn_ihgmm

    print(
        f"sklearn-ihgmm {sklearn_ihgmm.__version__}, Python {platform.python_version()}, "
        f"{os.cpu_count()} CPU(s), {platform.processor() or platform.machine()}"
    )

    print("\nDepth image -> DepthMapTransformer (0.1 m voxels) -> IHGaussianMixture")
    print(
        f"{'image':>26} {'pixels':>11} {'points':>7} {'comps':>6} {'transform s':>11} "
        f"{'fit s':>7} {'peak MB':>8} {'B/pixel':>8}"
    )
    images = [("rendered", 3840, 2160)]
    if not args.quick:
        images += [("box", 1920, 1080), ("box", 3840, 2160), ("box", 7680, 4320)]
    per_pixel = []
    for kind, w, h in images:
        r = run_case("image", kind, w, h)
        per_pixel.append(r["peak_bytes"] / r["pixels"])
        print(
            f"{kind + f' {w}x{h}':>26} {r['pixels']:>11} {r['points']:>7} "
            f"{r['components']:>6} {r['transform_s']:>11.3f} {r['fit_s']:>7.3f} "
            f"{mb(r['peak_bytes'])} {per_pixel[-1]:>8.1f}"
        )
    bpp = max(per_pixel)
    print(
        f"largest image in 1 GB (input uint16 2 B/pixel + {bpp:.1f} B/pixel peak): "
        f"{BUDGET / (bpp + 2) / 1e6:.0f} Mpixel"
    )

    print("\nPoint cloud (room surfaces, 1 cm noise) -> [voxel_filter 0.1 m] -> fit")
    print(
        f"{'cloud':>26} {'points fit':>11} {'comps':>6} {'filter s':>9} {'fit s':>7} "
        f"{'peak MB':>8} {'B/point':>8}"
    )
    clouds = [(1e6, "voxel"), (1e6, "raw")]
    if not args.quick:
        clouds += [(3e6, "voxel"), (1e5, "raw"), (3e6, "raw")]
    per_point = []
    for n, mode in clouds:
        r = run_case("cloud", n, mode)
        if mode == "raw":
            per_point.append(r["peak_bytes"] / r["points_in"])
        print(
            f"{f'{n:.0e} points, {mode}':>26} {r['points']:>11} {r['components']:>6} "
            f"{r['filter_s']:>9.3f} {r['fit_s']:>7.3f} {mb(r['peak_bytes'])} "
            f"{r['peak_bytes'] / r['points_in']:>8.1f}"
        )
    bpt = max(per_point)
    print(
        f"largest raw cloud fit in 1 GB (input 24 B/point + {bpt:.0f} B/point peak): "
        f"{BUDGET / (bpt + 24) / 1e6:.1f} million points"
    )
    if args.quick:
        return

    print("\nvoxel_filter, every point in its own voxel (uniform in a 1e6 m cube)")
    for n in (1e5, 1e6):
        r = run_case("voxels", n)
        print(
            f"{n:>10.0e} points -> {r['points']} voxels in {r['seconds']:.3f} s, peak "
            f"{mb(r['peak_bytes']).strip()} MB ({r['peak_bytes'] / n:.0f} B/point)"
        )

    print("\nHuge extents (each a clear error or a valid result)")
    for row in run_case("extents")["rows"]:
        print(f"  {row['case']:<48} {row['seconds']:7.3f} s  {row['outcome']}")


if __name__ == "__main__":
    main()
