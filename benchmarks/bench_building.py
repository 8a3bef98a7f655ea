"""A map of a building: thousands of frames through a floor of rooms into one map.

The floor is ``datasets.make_building(n_rooms)``; the camera walks one lap of
``datasets.building_path`` (10 frames a second at 0.5 m/s by default: a frame every
5 cm; 2,066 frames for 6 rooms), then the same poses again with new sensor noise
(``--free-path``: the tour goes on, and later laps pan with other phases), two and a
half laps in 5,000 frames. Each frame (640x480 by default, the Kinect's intrinsics
scaled as in ``make_depth_sequence``) is rendered with Kinect noise
(``render_depth_image``), voxel filtered at 0.1 m and fitted with ``IHGaussianMixture()``
in the camera frame ("fit"), then added with its pose to one
:class:`~sklearn_ihgmm.fusion.GaussianMixtureMap` ("add"); each step timed on its own
(wall clock and the process's CPU time), one thread.

Reported: time per frame of each step (median, 90th percentile, max, and over the last
500 frames); the map's components against frames, and at the end of each lap with the
surface seen so far (distinct 0.1 m cells of the frames' world points): a second lap
through the same rooms should add little; the peak resident memory of the process; the
reconstruction accuracy R of the map (0.1 m cells) on the world points of every
``--sample``-th frame (default: all) of the first lap, voxel filtered together (the
surface the map was built from).

Run from the repository root (a long run: in the background, at low priority)::

    PYTHONPATH=$PWD nohup nice -n 10 python benchmarks/bench_building.py \\
        --frames 5000 -o benchmarks/results/building.json > /tmp/building.log &
"""

import argparse
import json
import os
import resource
import time

import _common
import numpy as np

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._building import tour_length
from sklearn_ihgmm._kernels.gaussian import log_gaussian_and_mahalanobis
from sklearn_ihgmm._kernels.grid import SIGMA2
from sklearn_ihgmm.datasets import (
    _default_intrinsics,
    building_path,
    make_building,
    render_depth_image,
)
from sklearn_ihgmm.depth import DepthMapTransformer, voxel_filter
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.metrics import (
    _validate_points,
    counts_from_cells,
    point_cells,
)


def peak_rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def summary(seconds):
    s = 1e3 * np.asarray(seconds)
    return dict(
        median_ms=float(np.median(s)),
        p90_ms=float(np.percentile(s, 90)),
        max_ms=float(s.max()),
        last500_median_ms=float(np.median(s[-500:])),
    )


def cell_keys(points, size=0.1):
    """Distinct 0.1 m cells ``floor(p / size)`` of world points, packed in int64."""
    c = np.floor(points / size).astype(np.int64) + (1 << 20)  # |p| < 1e5 m
    return np.unique((c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2])


def map_r(points, gmap, grid_size=0.1, chunk=2000):
    """``reconstruction_accuracy(points, gmap)`` in bounded memory: a point's coverage
    (in some 3-sigma ellipsoid) from the map's crop to its chunk's box (every ellipsoid
    holding a point of the chunk is in it), not from a points x components matrix."""
    X, means, covs, prec = _validate_points(points, gmap, grid_size)
    order = np.lexsort((X[:, 2], X[:, 1], np.floor(X[:, 0])))  # chunks of nearby points
    covered = np.zeros(X.shape[0], dtype=bool)
    for start in range(0, X.shape[0], chunk):
        rows = order[start : start + chunk]
        index = gmap.components_in_box(X[rows].min(axis=0), X[rows].max(axis=0))
        if index.shape[0]:
            _, maha = log_gaussian_and_mahalanobis(X[rows], means[index], prec[index])
            covered[rows] = maha.min(axis=1) <= SIGMA2
    cell_ids, centres = point_cells(X, grid_size)
    counts = counts_from_cells(covered, cell_ids, centres, means, covs, prec, grid_size)
    return counts.reconstruction_accuracy


def run(args):
    floor = make_building(args.rooms, seed=args.seed)
    lap = tour_length(floor)
    frames_per_lap = int(np.ceil(lap / args.speed * args.fps))  # building_path's lap
    if args.free_path:  # the tour goes on: later laps look round with other phases
        poses = building_path(floor, args.frames, seed=args.seed, fps=args.fps, speed=args.speed)
    else:  # the first lap's poses again and again, with new sensor noise
        lap_poses = building_path(floor, seed=args.seed, fps=args.fps, speed=args.speed)
        poses = np.concatenate([lap_poses] * (args.frames // len(lap_poses) + 1))[: args.frames]
    intrinsics = _default_intrinsics(args.width, args.height)  # make_depth_sequence's
    cam = dict(intrinsics, width=args.width, height=args.height)
    transformer = DepthMapTransformer(**intrinsics, depth_scale=1000.0)
    gmap = GaussianMixtureMap(absorb=args.absorb)
    rss_start = peak_rss_mib()
    times = {"render": [], "fit": [], "add": []}  # wall clock
    cpu = {"render": [], "fit": [], "add": []}  # this process's CPU time
    n_components, samples, cells = [], [], []
    load_start = os.getloadavg()
    started = time.perf_counter()
    for i, pose in enumerate(poses):
        clock = [(time.perf_counter(), time.process_time())]
        depth = render_depth_image(
            floor,
            pose,
            **cam,
            noise="kinect",
            seed=np.random.default_rng([args.seed, i]),
            disparity_focal=525.0,
        )
        clock.append((time.perf_counter(), time.process_time()))
        points = transformer.fit_transform(depth)
        model = IHGaussianMixture().fit(points)
        clock.append((time.perf_counter(), time.process_time()))
        gmap.add(model, pose)
        clock.append((time.perf_counter(), time.process_time()))
        for step, (a, b) in zip(("render", "fit", "add"), zip(clock, clock[1:])):
            times[step].append(b[0] - a[0])
            cpu[step].append(b[1] - a[1])
        n_components.append(gmap.n_components_)
        world = points @ pose[:3, :3].T + pose[:3, 3]
        cells.append(cell_keys(world))
        if i < frames_per_lap and i % args.sample == 0:
            samples.append(world)
        if (i + 1) % 250 == 0:
            print(
                f"frame {i + 1}: {gmap.n_components_} components, fit "
                f"{1e3 * np.median(times['fit'][-250:]):.1f} ms, add "
                f"{1e3 * np.median(times['add'][-250:]):.1f} ms (CPU "
                f"{1e3 * np.median(cpu['fit'][-250:]):.1f}, "
                f"{1e3 * np.median(cpu['add'][-250:]):.1f}), peak RSS "
                f"{peak_rss_mib():.0f} MiB, load {os.getloadavg()[0]:.2f}, "
                f"{time.perf_counter() - started:.0f} s",
                flush=True,
            )
    load_end = os.getloadavg()
    laps = [  # the surface seen so far: distinct 0.1 m cells of the frames' points
        dict(
            lap=k + 1,
            frame=f,
            n_components=n_components[f - 1],
            cells_seen=int(np.unique(np.concatenate(cells[:f])).shape[0]),
        )
        for k, f in enumerate(range(frames_per_lap, args.frames + 1, frames_per_lap))
    ]
    growth = surface_growth = None
    if len(laps) >= 2:
        growth = laps[1]["n_components"] / laps[0]["n_components"] - 1.0
        surface_growth = laps[1]["cells_seen"] / laps[0]["cells_seen"] - 1.0
    sampled = voxel_filter(np.vstack(samples), 0.1)
    results = dict(
        cpu=_common.cpu_model(),
        loadavg_start=list(load_start),
        loadavg_end=list(load_end),
        settings=dict(
            rooms=args.rooms,
            image=[args.width, args.height],
            frames=args.frames,
            fps=args.fps,
            speed=args.speed,
            seed=args.seed,
            free_path=args.free_path,
            absorb=args.absorb,
            lap_m=lap,
            frames_per_lap=frames_per_lap,
            map_has_index=hasattr(gmap, "components_in_box"),
        ),
        floor=dict(bounds=floor.bounds.tolist(), triangles=int(len(floor.faces))),
        time_per_frame={k: summary(v) for k, v in times.items()},
        cpu_time_per_frame={k: summary(v) for k, v in cpu.items()},
        n_components_final=int(gmap.n_components_),
        n_components_every_100=n_components[99::100],
        laps=laps,
        second_lap_growth=growth,
        second_lap_surface_growth=surface_growth,
        peak_rss_mib=peak_rss_mib(),
        peak_rss_mib_before_run=rss_start,
        map_wire_bytes=int(gmap.nbytes_),
        wall_s=time.perf_counter() - started,
    )
    start = time.perf_counter()
    results["R_map_on_sampled_frames"] = dict(
        frames=len(samples),
        points=int(sampled.shape[0]),
        R=float(map_r(sampled, gmap)),
        seconds=time.perf_counter() - start,
    )
    return results


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--rooms", type=int, default=6)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--speed", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--free-path",
        action="store_true",
        help="let the tour go on (later laps pan with other phases) instead of repeating "
        "the first lap's poses",
    )
    parser.add_argument(
        "--absorb",
        type=lambda v: None if v == "none" else float(v),
        default=None,
        help="GaussianMixtureMap(absorb=...): radius of the absorption test in standard "
        "deviations, or 'none' (the default)",
    )
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--sample", type=int, default=1, help="R on every n-th frame")
    parser.add_argument("-o", "--output", help="write the results here (JSON)")
    args = parser.parse_args(argv)
    results = run(args)
    print(json.dumps(results, indent=1))
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(results, fh, indent=1)
    return results


if __name__ == "__main__":
    main()
