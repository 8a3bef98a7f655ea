"""Occupancy against OctoMap: GMMap's protocol on TUM fr1/xyz and on the synthetic room.

Maps are built from 4 of every 5 frames and scored on the 5th frames' rays (pixels
strided by 8): an occupied sample at each measured point, free samples every 0.1 m
from 0.1 m to 5 cm before the measured depth. Scores: ROC-AUC of the occupancy
probability, the share of occupied samples called free (p < 0.2), the share of free
samples called free; bytes on the wire (ours: the float32 records of the occupied and
the free map; OctoMap: ``.bt``), bytes in memory, build time per frame, query time.
On the synthetic room the same samples are also labelled from the mesh (the test
frames rendered without noise): the true occupancy along those rays. The shared
ICL-NUIM and Redwood folders (5 frames each: 4 built, 1 scored) get the same protocol
through the package's folder reader (the harness's own reader takes TUM's layout only).

The labels, the split and OctoMap's maps are ``../shared/tools/occupancy_harness.py``'s
own (imported, not copied), so this script gives the harness's figures; ``build`` is
also the harness's ``--model``::

    python ../shared/tools/occupancy_harness.py ../shared/data/tum_fr1_xyz \\
        --model benchmarks.bench_occupancy:build

Variants (``--variants``): ``fused`` (the default free space, fused in the frame and
across frames), ``slabs`` (GMMap's reference: one Gaussian per image tile and depth slab,
length-weighted rays, no fusion), ``slabs+map`` (the same, fused across frames by the
map). Also: occupancy queries per second on one thread at 10^5 components (a synthetic
building), and the free-space step against the frame's fit in the same process.

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_occupancy.py [--quick] [-o out.json]
"""

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402, F401  (one thread everywhere; before numpy)
import numpy as np  # noqa: E402

from sklearn_ihgmm.camera import Intrinsics  # noqa: E402
from sklearn_ihgmm.fusion import GaussianMixtureMap  # noqa: E402
from sklearn_ihgmm.maps.free_space import free_space_gaussians  # noqa: E402
from sklearn_ihgmm.maps.occupancy import GaussianOccupancy  # noqa: E402

#: Free space as the map receives it; the map's own defaults for the surfaces.
FREE = dict(margin=0.03, tolerance=0.02, tile=80, weight=2.5, near_surface=0.25, near_tile=160)
#: Free space fused across frames: GMMap's nearest rule, Hellinger 0.97.
FREE_MERGE = 0.97
#: GMMap's slabs: one Gaussian per image tile and depth slab, length-weighted, no layer.
SLABS = dict(tolerance=None, weighting="length", tile=160, near_surface=None)
VARIANTS = {
    "fused": dict(free=FREE, fuse_frames=True),
    "slabs": dict(free=dict(SLABS), fuse_frames=False),
    "slabs+map": dict(free=dict(SLABS), fuse_frames=True),
    # the free space inside the surfaces' map: add(..., free_space=FREE), the map's rules
    "in-map": dict(free=FREE, in_map=True),
}


def harness():
    """``occupancy_harness`` from ``$IHGMM_TOOLS`` or ``../shared/tools``, or None."""
    env = os.environ.get("IHGMM_TOOLS")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "tools"
    path = root / "occupancy_harness.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("occupancy_harness", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _camera(i):
    return Intrinsics(i["fx"], i["fy"], i["cx"], i["cy"], depth_scale=i["depth_scale"])


def build_map(train, free=FREE, fuse_frames=True, length_scale=None, in_map=False):
    """(occupancy, nbytes, stats) of a map of ``train`` frames (the harness's tuples)."""
    if in_map:
        return _build_in_map(train, free)
    occupied = GaussianMixtureMap(intrinsics=_camera(train[0][1]))
    fused = GaussianMixtureMap(merge="nearest", merge_threshold=FREE_MERGE)
    parts = []
    t_fit = t_free = 0.0
    for depth, intr, pose in train:
        t0 = time.perf_counter()
        occupied.add(depth, pose=pose, intrinsics=_camera(intr))
        t1 = time.perf_counter()
        m, mu, c = free_space_gaussians(depth, _camera(intr), pose=pose, **free)
        t_free += time.perf_counter() - t1
        t_fit += t1 - t0
        if free.get("weighting") == "length":  # metres of ray -> the surfaces' units
            m = m * (length_scale or _length_scale(depth, intr))
        if fuse_frames:
            fused.add_components(m, mu, c)
        parts.append((m, mu, c))
    if fuse_frames:
        fm, fmu, fc = fused.masses_, fused.means_, fused.covariances_
        nbytes = len(occupied.to_bytes()) + len(fused.to_bytes())
    else:
        fm, fmu, fc = (np.concatenate([p[k] for p in parts]) for k in range(3))
        nbytes = len(occupied.to_bytes()) + 16 + 40 * len(fm)  # one float32 record
    kinds = np.r_[np.zeros(occupied.n_components_, bool), np.ones(len(fm), bool)]
    occ = GaussianOccupancy(
        np.r_[occupied.masses_, fm],
        np.r_[occupied.means_, fmu],
        np.r_[occupied.covariances_, fc],
        kinds,
    )
    stats = dict(
        n_occupied=occupied.n_components_,
        n_free=int(len(fm)),
        memory_bytes=_memory(occ),
        fit_ms_per_frame=1e3 * t_fit / len(train),
        free_ms_per_frame=1e3 * t_free / len(train),
    )
    return occ, nbytes, stats


def _build_in_map(train, free):
    """One map of surfaces and free space (``add(..., free_space=free)``); its bytes
    are the map's float32 record (surfaces and free space in one)."""
    gmap = GaussianMixtureMap(intrinsics=_camera(train[0][1]))
    t0 = time.perf_counter()
    for depth, intr, pose in train:
        gmap.add(depth, pose=pose, intrinsics=_camera(intr), free_space=free)
    t_add = time.perf_counter() - t0
    occ = gmap.occupancy_model()
    nbytes = len(gmap.to_bytes())
    stats = dict(
        n_occupied=gmap.n_components_,
        n_free=gmap.n_free_components_,
        memory_bytes=_memory(occ),
        add_ms_per_frame=1e3 * t_add / len(train),
    )
    return occ, nbytes, stats


def _length_scale(depth, intr):
    """Length-weighted rays in the volume weighting's units (voxels of 0.1 m), on average.

    A ray of stride 4 at depth z stands for (4 z / f)^2 of cross-section: its metre of
    length is that much volume; the mean over the frame's returns.
    """
    z = depth[depth > 0] / intr["depth_scale"]
    area = (4 * z / intr["fx"]) * (4 * z / intr["fy"])
    return float(np.mean(area)) / 0.1**3


def _memory(occ):
    arrays = (occ._params, occ._starts, occ._items)
    return int(sum(a.nbytes for a in arrays))


def build(train):
    """The harness's ``--model``: (occupancy callable, bytes on the wire)."""
    occ, nbytes, stats = build_map(train)
    print(f"  ours: {stats}", file=sys.stderr)
    return occ.occupancy, nbytes


def _samples(H, test, n_eval, seed=0):
    occ, free = H.labels(test)
    rng = np.random.default_rng(seed)
    o = occ[rng.choice(len(occ), min(n_eval, len(occ)), replace=False)]
    f = free[rng.choice(len(free), min(n_eval, len(free)), replace=False)]
    return o, f


def _row(name, H, occupancy, nbytes, ms, samples, memory=None, extra=None):
    t0 = time.perf_counter()
    p_o, p_f = np.asarray(occupancy(samples[0])), np.asarray(occupancy(samples[1]))
    query_us = 1e6 * (time.perf_counter() - t0) / (len(samples[0]) + len(samples[1]))
    s = H.score(p_o, p_f)
    row = dict(
        name=name,
        auc=s["auc"],
        occupied_called_free=s["occ_called_free"],
        free_called_free=s["free_called_free"],
        wire_bytes=int(nbytes),
        memory_bytes=memory,
        build_ms_per_frame=ms,
        query_us_per_point=query_us,
        **(extra or {}),
    )
    print(
        f"{name:28s} AUC {row['auc']:.3f}  occupied called free "
        f"{100 * row['occupied_called_free']:5.2f} %  free called free "
        f"{100 * row['free_called_free']:5.1f} %  {nbytes / 1e3:6.1f} KB  "
        f"memory {'-' if memory is None else f'{memory / 1e3:.1f} KB':>9}  build {ms:6.1f} "
        f"ms/frame  query {query_us:6.2f} us/point",
        flush=True,
    )
    return row


def _octomap_memory(train, res):
    import octomap

    tree = octomap.OcTree(res)
    for d, i, T in train:
        h, w = d.shape
        v, u = np.mgrid[0:h:2, 0:w:2]
        z = d[v, u].astype(np.float64) / i["depth_scale"]
        ok = z > 0
        dirs = np.c_[(u[ok] - i["cx"]) / i["fx"], (v[ok] - i["cy"]) / i["fy"], np.ones(ok.sum())]
        p = (dirs * z[ok][:, None]) @ T[:3, :3].T + T[:3, 3]
        tree.insertPointCloud(np.ascontiguousarray(p), np.ascontiguousarray(T[:3, 3]))
    return int(tree.memoryUsage())


def compare(H, frames, variants, n_eval, truth_frames=None):
    """Rows of our variants and OctoMap 5 / 10 cm on ``frames`` (harness tuples)."""
    train, test = H.split(frames)
    samples = _samples(H, test, n_eval)
    print(f"{len(train)} frames build, {len(test)} score", flush=True)
    truth = _samples(H, truth_frames, n_eval) if truth_frames is not None else None
    for name in variants:  # untimed: the first map in a process loads its kernels
        build_map(train[:2], **VARIANTS[name])
    rows = []
    for name in variants:
        t0 = time.perf_counter()
        occ, nbytes, stats = build_map(train, **VARIANTS[name])
        ms = 1e3 * (time.perf_counter() - t0) / len(train)
        memory = stats.pop("memory_bytes")
        rows.append(_row(name, H, occ.occupancy, nbytes, ms, samples, memory, stats))
        if truth is not None:
            rows.append(_row(name + " vs mesh", H, occ.occupancy, nbytes, ms, truth))
    for res in (0.05, 0.1):
        name = f"OctoMap {res * 100:.0f} cm"
        t0 = time.perf_counter()
        occupancy, nbytes = H.octomap_map(train, res)
        ms = 1e3 * (time.perf_counter() - t0) / len(train)
        memory = _octomap_memory(train, res)
        rows.append(_row(name, H, occupancy, nbytes, ms, samples, memory))
        if truth is not None:
            rows.append(_row(name + " vs mesh", H, occupancy, nbytes, ms, truth))
    return rows


def folder_frames(path):
    """A posed RGB-D folder of any layout the package reads, as harness tuples."""
    from sklearn_ihgmm._rgbd_folders import read_rgbd_folder

    folder = read_rgbd_folder(path)
    c = folder.camera
    intr = dict(fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, depth_scale=c.depth_scale)
    return [(np.asarray(f.depth, dtype=np.uint16), dict(intr), f.pose) for f in folder.frames]


#: The other shared folders: (result key, folder, title).
FOLDERS = [
    ("icl_nuim", "synthetic_iclnuim_slambook2", "ICL-NUIM living room (rendered, noise-free)"),
    ("redwood", "synthetic_redwood_livingroom1_open3d", "Redwood living room (simulated noise)"),
]


def synthetic_room(n_frames):
    """The synthetic room's frames as harness tuples, and its test frames without noise."""
    from sklearn_ihgmm.datasets import make_depth_sequence, render_depth_image

    seq = make_depth_sequence(n_frames, seed=0, depth_scale=5000.0)
    intr = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy, depth_scale=seq.depth_scale)
    frames = [(d, dict(intr), T) for d, T in zip(seq.depth, seq.poses)]
    clean = [
        (
            render_depth_image(
                seq.mesh, T, width=seq.width, height=seq.height, depth_scale=5000.0,
                noise=None, fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy,
            ),
            dict(intr),
            T,
        )
        for k, (d, i, T) in enumerate(frames)
        if k % 5 == 4
    ]  # fmt: skip
    return frames, clean


def building_map(n_components=100_000, seed=0):
    """(masses, means, covariances, free) of a synthetic building of rooms.

    4 m x 4 m x 3 m rooms on a square floor plan; each room's walls, floor and ceiling
    carry thin surface Gaussians (5-15 cm across, 1 cm thick) and its volume free-space
    Gaussians (0.3-0.6 m), about 100 and 60 per room as in the fused TUM map.
    """
    rng = np.random.default_rng(seed)
    n_rooms = int(np.ceil(n_components / 160))
    side = int(np.ceil(np.sqrt(n_rooms)))
    n_occ, n_free = 100 * n_rooms, 60 * n_rooms
    room = rng.integers(0, side, (n_occ + n_free, 2)) * 4.0
    means = np.empty((n_occ + n_free, 3))
    scales = np.empty((n_occ + n_free, 3))
    axis = rng.integers(0, 3, n_occ)  # the wall's normal: x, y or z
    means[:n_occ] = rng.uniform(0, 1, (n_occ, 3)) * [4, 4, 3]
    far = np.array([4.0, 4.0, 3.0])[axis]
    means[np.arange(n_occ), axis] = np.where(rng.uniform(size=n_occ) < 0.5, 0.0, far)
    scales[:n_occ] = rng.uniform(0.05, 0.15, (n_occ, 3))
    scales[np.arange(n_occ), axis] = 0.01
    means[n_occ:] = rng.uniform(0.5, 1, (n_free, 3)) * [3.5, 3.5, 2.5]
    scales[n_occ:] = rng.uniform(0.3, 0.6, (n_free, 3))
    means[:, :2] += room
    covs = np.einsum("ki,ij->kij", scales**2, np.eye(3))
    masses = rng.uniform(10, 500, len(means))
    free = np.r_[np.zeros(n_occ, bool), np.ones(n_free, bool)]
    return masses, means, covs, free


def query_speed(n_components=100_000, n_queries=1_000_000, seed=0):
    """Occupancy queries per second on one thread: :func:`building_map`, queries
    uniform in the building's volume (``bench_occupancy_queries.py`` has more)."""
    masses, means, covs, free = building_map(n_components, seed)
    rng = np.random.default_rng(seed + 1)
    t0 = time.perf_counter()
    occ = GaussianOccupancy(masses, means, covs, free)
    build_s = time.perf_counter() - t0
    hi = means.max(axis=0)
    X = rng.uniform(0, 1, (n_queries, 3)) * hi
    occ.occupancy(X[:10])  # compiled
    walls, cpus = [], []
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        p = occ.occupancy(X)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    out = dict(
        n_components=int(len(means)),
        build_s=build_s,
        queries_per_s=n_queries / float(np.median(walls)),
        queries_per_cpu_s=n_queries / float(np.median(cpus)),
        known_share=float(np.mean(p != 0.5)),
        candidates_per_query=_candidates(occ, X),
        memory_bytes=_memory(occ),
    )
    print(
        f"occupancy at {out['n_components']:,} components: "
        f"{out['queries_per_s'] / 1e6:.2f} M queries/s wall, "
        f"{out['queries_per_cpu_s'] / 1e6:.2f} M per CPU second (median of 5; "
        f"{100 * out['known_share']:.0f} % of the points known, "
        f"{out['candidates_per_query']:.1f} candidates per query), grid built in "
        f"{out['build_s']:.2f} s",
        flush=True,
    )
    return out


def _candidates(occ, X):
    """Mean number of components listed in the cells of the points ``X``."""
    g = np.floor((X - occ._origin) / occ._cell).astype(np.int64)
    inside = np.all((g >= 0) & (g < occ._dims), axis=1)
    c = (g[inside, 0] * occ._dims[1] + g[inside, 1]) * occ._dims[2] + g[inside, 2]
    return float(np.sum(occ._starts[c + 1] - occ._starts[c]) / len(X))


def free_space_cost(frames, repeats=3):
    """The free-space step against the frame's fit (voxel filter and IH-GMM), interleaved.

    Per frame, the best of ``repeats`` of each, after one warm-up of both; medians over
    the frames.
    """
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.depth import DepthMapTransformer

    def fit(depth, cam):
        points = DepthMapTransformer.from_intrinsics(cam, voxel_size=0.1).fit_transform(depth)
        return IHGaussianMixture().fit(points)

    fit_ms, free_ms = [], []
    for k, (depth, intr, pose) in enumerate(frames):
        cam = _camera(intr)
        if k == 0:
            fit(depth, cam), free_space_gaussians(depth, cam, pose=pose, **FREE)
        fit_ms.append(_common.best_ms(lambda: fit(depth, cam), repeats))
        free_ms.append(
            _common.best_ms(lambda: free_space_gaussians(depth, cam, pose=pose, **FREE), repeats)
        )
    out = dict(
        fit_ms=float(np.median(fit_ms)),
        free_space_ms=float(np.median(free_ms)),
        ratio=float(np.median(np.array(free_ms) / np.array(fit_ms))),
    )
    print(
        f"free space {out['free_space_ms']:.1f} ms per frame, fit {out['fit_ms']:.1f} ms: "
        f"{100 * out['ratio']:.0f} % of the fit (medians over {len(frames)} frames)",
        flush=True,
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="TUM only, 20k samples")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--n-eval", type=int, default=60000)
    ap.add_argument("--room-frames", type=int, default=30)
    ap.add_argument("--only", choices=["speed", "cost"], help="one measurement alone")
    ap.add_argument("-o", "--output")
    a = ap.parse_args(argv)
    H = harness()
    result = dict(cpu=_common.cpu_model(), loadavg_start=os.getloadavg())
    print(f"CPU {result['cpu']}, load {result['loadavg_start']}", flush=True)
    data = _common.shared_data()
    if a.only == "cost" and H is not None and data is not None:
        result["free_space_cost"] = free_space_cost(H.read_tum(str(data / "tum_fr1_xyz")))
        a.output and Path(a.output).write_text(json.dumps(result, indent=1))
        return
    result["query_speed"] = query_speed(n_queries=200_000 if a.quick else 1_000_000)
    if a.only == "speed":
        a.output and Path(a.output).write_text(json.dumps(result, indent=1))
        return
    if H is None:
        print("occupancy_harness.py not found: no accuracy rows", file=sys.stderr)
    else:
        n_eval = 20000 if a.quick else a.n_eval
        if data is not None:
            print("\nTUM fr1/xyz", flush=True)
            frames = H.read_tum(str(data / "tum_fr1_xyz"))
            result["free_space_cost"] = free_space_cost(frames[:6] if a.quick else frames)
            result["tum"] = compare(H, frames, a.variants, n_eval)
            for key, name, title in [] if a.quick else FOLDERS:
                print(f"\n{title}", flush=True)
                result[key] = compare(H, folder_frames(data / name), ["fused"], n_eval)
        if not a.quick:
            print("\nsynthetic room", flush=True)
            frames, clean = synthetic_room(a.room_frames)
            result["room"] = compare(H, frames, a.variants, n_eval, truth_frames=clean)
    result["loadavg_end"] = os.getloadavg()
    print(f"load at the end {result['loadavg_end']}")
    if a.output:
        Path(a.output).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
