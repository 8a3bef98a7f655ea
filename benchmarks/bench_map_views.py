"""Rendering a view of a map and registering a frame against it, at 10^3 and 10^5 components.

The maps are built as in the map-scale benchmark: the model of one real TUM fr1/xyz
frame (frame 0, ``IHGaussianMixture()`` on its 0.1 m voxel-filtered points, camera
frame) is added to a :class:`~sklearn_ihgmm.fusion.GaussianMixtureMap` at places 4 m
apart on a square grid across the camera's view (x, y), nearest places first, so that
nothing merges and the smaller map is the part of the larger one nearest the first
place. Timed, one thread, interleaved over the map sizes, medians:

* ``render``: ``render_depth(map, pose=place 0, far=5.0)``, 640x480 with the TUM camera
  (the frustum between ``near`` and 5 m; the index gives the candidates). The images of
  all sizes must be identical.
* ``register``: ``register(frame 5's model, map, init)`` with ``init`` frame 5's
  ground-truth pose relative to frame 0 (the map is cropped to the source at ``init``).
  The poses of all sizes must be identical.
* the same without the index, for reference: ``render_depth(map, pose)`` (every
  component; no ``far``) and ``register(frame 5's model, map.model_, init)``.

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_map_views.py [--sizes 1000 100000] [-o FILE]
"""

import argparse
import json
import os
import sys
import time
import warnings

import _common
import numpy as np

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.io import read_tum_folder
from sklearn_ihgmm.registration import register
from sklearn_ihgmm.render import render_depth

SPACING = 4.0  # metres between the places
FAR = 5.0  # metres: the far limit of the rendered view (the frame's depths reach ~3 m)


def grid_places(n):
    """``n`` translations on a square grid in x, y, nearest the origin first."""
    side = int(np.ceil(np.sqrt(n))) + 2
    ij = np.stack(np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1)), -1)
    ij = ij.reshape(-1, 2)
    ij = ij[np.lexsort((ij[:, 1], ij[:, 0], np.hypot(ij[:, 0], ij[:, 1])))][:n]
    return np.c_[SPACING * ij, np.zeros(n)]


def build_map(model, n_components):
    gmap = GaussianMixtureMap()
    n_places = int(np.ceil(n_components / model.n_components_))
    pose = np.eye(4)
    for place in grid_places(n_places):
        pose[:3, 3] = place
        gmap.add(model, pose)
    return gmap


def timed(f, *args, **kwargs):
    """``((wall seconds, CPU seconds of this process), f's result)``: on a shared machine
    the CPU time is the steadier of the two."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = f(*args, **kwargs)
    return (time.perf_counter() - wall, time.process_time() - cpu), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 100_000])
    parser.add_argument("--repeats", type=int, default=31)
    parser.add_argument("--repeats-unindexed", type=int, default=3)
    parser.add_argument("-o", "--output", help="write the results here (JSON)")
    args = parser.parse_args(argv)
    data = _common.shared_data()
    if data is None:
        sys.exit("the shared TUM frames are needed ($IHGMM_DATA or ../shared/data)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = read_tum_folder(data / "tum_fr1_xyz", max_frames=6)
    transformer = DepthMapTransformer.from_intrinsics("tum_fr1")
    model0, model5 = (
        IHGaussianMixture().fit(transformer.fit_transform(frames[i].depth)) for i in (0, 5)
    )
    init = np.linalg.inv(frames[0].pose) @ frames[5].pose  # frame 5 in frame 0's camera
    indexed = hasattr(GaussianMixtureMap, "components_in_box")
    maps = {}
    for size in args.sizes:
        (seconds, _), maps[size] = timed(build_map, model0, size)
        print(f"map of {maps[size].n_components_} components built in {seconds:.1f} s")
    view = dict(pose=np.eye(4), intrinsics="tum_fr1", width=640, height=480)
    # warm up: compile the kernels
    render_depth(maps[args.sizes[0]], far=FAR, **view)
    register(model5, maps[args.sizes[0]], init)
    load_start = os.getloadavg()
    times = {size: {"render": [], "register": []} for size in args.sizes}
    images, poses = {}, {}
    for r in range(args.repeats):
        for size in args.sizes[:: 1 if r % 2 == 0 else -1]:  # ABBA: no order favoured
            t, images[size] = timed(render_depth, maps[size], far=FAR, **view)
            times[size]["render"].append(t)
            t, result = timed(register, model5, maps[size], init)
            times[size]["register"].append(t)
            poses[size] = result.pose
    unindexed = {size: {"render": [], "register": []} for size in args.sizes}
    for r in range(args.repeats_unindexed):
        for size in args.sizes[:: 1 if r % 2 == 0 else -1]:
            t, image = timed(render_depth, maps[size], **view)
            unindexed[size]["render"].append(t)
            with warnings.catch_warnings():  # the whole grid of places is flat
                warnings.simplefilter("ignore")
                t, _ = timed(register, model5, maps[size].model_, init)
            unindexed[size]["register"].append(t)
    load_end = os.getloadavg()
    first = args.sizes[0]
    same_images = all(np.array_equal(images[first], images[s]) for s in args.sizes)
    same_poses = all(np.array_equal(poses[first], poses[s]) for s in args.sizes)

    def ms(samples, which):  # which: 0 wall, 1 CPU
        return 1e3 * float(np.median([s[which] for s in samples]))

    rows = []
    for size in args.sizes:
        row = dict(n_components=maps[size].n_components_)
        for which, clock in ((0, "wall"), (1, "cpu")):
            for kind in ("render", "register"):
                row[f"{kind}_{clock}_ms"] = ms(times[size][kind], which)
                row[f"{kind}_{clock}_ratio"] = row[f"{kind}_{clock}_ms"] / ms(
                    times[first][kind], which
                )
            row[f"render_all_{clock}_ms"] = ms(unindexed[size]["render"], which)
            row[f"register_model_{clock}_ms"] = ms(unindexed[size]["register"], which)
        rows.append(row)
    results = dict(
        cpu=_common.cpu_model(),
        loadavg_start=list(load_start),
        loadavg_end=list(load_end),
        map_has_index=indexed,
        frame_components=[model0.n_components_, model5.n_components_],
        far=FAR,
        repeats=args.repeats,
        images_identical_across_sizes=bool(same_images),
        poses_identical_across_sizes=bool(same_poses),
        rows=rows,
    )
    print(f"CPU {results['cpu']}; load {load_start} -> {load_end}; index: {indexed}")
    for clock in ("wall", "cpu"):
        print(
            f"{clock}: components | render ms (ratio) | register ms (ratio) | every "
            "component: render, register model_ ms"
        )
        for r in rows:
            print(
                f"{r['n_components']:>10} | {r[f'render_{clock}_ms']:8.2f} "
                f"({r[f'render_{clock}_ratio']:.2f}) | {r[f'register_{clock}_ms']:8.2f} "
                f"({r[f'register_{clock}_ratio']:.2f}) | {r[f'render_all_{clock}_ms']:.1f}, "
                f"{r[f'register_model_{clock}_ms']:.1f}"
            )
    print(f"images identical across sizes: {same_images}; poses identical: {same_poses}")
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(results, fh, indent=1)
    return results


if __name__ == "__main__":
    main()
