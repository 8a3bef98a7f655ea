"""Map operations that must cost what they touch, this tree against a git ref; JSON out.

The maps of ``bench_map_scale.py`` (one real TUM fr1/xyz frame's model copied to places
4 m apart), built by this tree's package and by the package at ``--baseline`` (loaded
beside it from git), then, one thread, in one process, each pair interleaved:

- ``crop``, ``components_in_box`` and ``components_near`` of a 1 m box (a 0.5 m
  radius) centred on a random component, median microseconds over ``--queries``;
- ``render_depth(map, pose=..., far=4)`` of a 64x48 view of one place, median ms;
- ``apply_delta`` on a copy of the map of the delta of one ``add`` (the frame at a new
  place), median ms over ``--repeats`` adds;
- ``reconstruction_accuracy(points, map)``: time and tracemalloc's peak, on the points
  of every 8th pixel of the frame (no voxel filter) copied to the places of the map
  (this tree at every size, the baseline only while its points x components matrices
  fit in ``--dense-max-gb``).

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_map_ops.py [--sizes 1000 1000000]
        [--baseline c981591] [-o benchmarks/results/map_ops.json]
"""

import argparse
import copy
import json
import sys
import time
import tracemalloc
from pathlib import Path

import _common  # noqa: F401  (one thread everywhere; before numpy)
import bench_map_scale as scale
import numpy as np

from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import DepthMapTransformer

ROOT = Path(__file__).resolve().parent


def interleaved(calls, args_list, warm=True):
    """Median microseconds of each call over the arguments, the calls interleaved."""
    times = {name: [] for name in calls}
    for args in args_list:
        for name, fn in calls.items():
            if warm:
                fn(*args)
            start = time.perf_counter()
            fn(*args)
            times[name].append(time.perf_counter() - start)
    return {name: 1e6 * float(np.median(t)) for name, t in times.items()}


def region_queries(maps, n_queries):
    rng = np.random.default_rng(0)
    means = maps["this tree"]._means
    centres = means[rng.integers(0, means.shape[0], n_queries)]
    calls = {}
    for tag, g in maps.items():
        calls[f"components_in_box, {tag}"] = g.components_in_box
        calls[f"crop, {tag}"] = g.crop
        calls[f"components_near, {tag}"] = (
            lambda g: lambda lo, hi: g.components_near(0.5 * (lo + hi), 0.5)
        )(g)
    return interleaved(calls, [(c - 0.5, c + 0.5) for c in centres])


def renders(maps, renderers, repeats):
    cam = dict(fx=50.0, fy=50.0, cx=31.5, cy=23.5, width=64, height=48)
    pose = np.eye(4)
    pose[:3, 3] = scale.places(1, 1)[0] + [0.0, 0.0, -1.5]  # looking at one place
    calls = {
        tag: (lambda g, r: lambda: r(g, pose=pose, far=4.0, **cam))(maps[tag], renderers[tag])
        for tag in maps
    }
    images = {tag: fn() for tag, fn in calls.items()}
    same = all(np.array_equal(images["this tree"], im) for im in images.values())
    out = {k: v / 1e3 for k, v in interleaved(calls, [()] * repeats).items()}
    return dict(ms=out, same_image=same, filled_pixels=int((images["this tree"] > 0).sum()))


def deltas(maps, model, first_place, repeats):
    receivers = {tag: copy.deepcopy(g) for tag, g in maps.items()}
    times = {tag: [] for tag in maps}
    for r in range(repeats):
        frame = scale.moved(model, scale.places(1, first_place + r)[0])
        for tag, sender in maps.items():
            since = sender.version_
            blob = sender.add(frame).delta(since)
            start = time.perf_counter()
            receivers[tag].apply_delta(blob)
            times[tag].append(time.perf_counter() - start)
    same = all(
        np.array_equal(receivers[tag].means_, maps[tag].means_)
        and receivers[tag]._digests[receivers[tag].version_]
        == maps[tag]._digests[maps[tag].version_]
        for tag in maps
    )
    return dict(ms={t: 1e3 * float(np.median(v)) for t, v in times.items()}, same_map=same)


def accuracy(maps, metrics, points, dense_max_gb):
    out = {}
    for tag, g in maps.items():
        n, k = points.shape[0], g.n_components_
        dense_gb = 2 * 8 * n * k / 1e9  # log-densities and Mahalanobis, float64
        if tag != "this tree" and dense_gb > dense_max_gb:
            out[tag] = dict(skipped=f"its matrices would take {dense_gb:.1f} GB")
            continue
        tracemalloc.start()
        start = time.perf_counter()
        r = metrics[tag].reconstruction_accuracy(points, g)
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out[tag] = dict(R=float(r), seconds=seconds, peak_mb=peak / 1e6, dense_gb=dense_gb)
    return dict(points=int(points.shape[0]), **out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 1000000])
    parser.add_argument("--baseline", default="c981591", help="git ref of the package before")
    parser.add_argument("--queries", type=int, default=400, help="region queries (median)")
    parser.add_argument("--repeats", type=int, default=20, help="renders and deltas (median)")
    parser.add_argument("--accuracy-max", type=int, default=20000, help="largest map for R")
    parser.add_argument("--dense-max-gb", type=float, default=2.0)
    parser.add_argument("-o", "--output", default=str(ROOT / "results" / "map_ops.json"))
    args = parser.parse_args(argv)
    data = _common.shared_data()
    if data is None:
        print("shared TUM frames not found: nothing to measure", file=sys.stderr)
        return 1
    import importlib

    from sklearn_ihgmm import metrics
    from sklearn_ihgmm.maps import GaussianMixtureMap
    from sklearn_ihgmm.render import render_depth

    Base = scale.load_baseline(args.baseline)
    classes = {"this tree": GaussianMixtureMap, args.baseline: Base}
    renderers = {"this tree": render_depth, args.baseline: None}
    metric_modules = {"this tree": metrics, args.baseline: None}
    if Base is not None:
        renderers[args.baseline] = importlib.import_module("sklearn_ihgmm_base.render").render_depth
        metric_modules[args.baseline] = importlib.import_module("sklearn_ihgmm_base.metrics")
    else:
        classes.pop(args.baseline)
    model = scale.frame_model(data)
    depth = _common.tum_depths(data)[0]
    points_of = DepthMapTransformer.from_intrinsics(
        Intrinsics.preset("tum_fr1"), voxel_size=None, pixel_stride=8
    )
    cam = points_of.fit_transform(depth)  # every 8th pixel's point, no voxel filter
    for module in metric_modules.values():  # compiled and warm
        if module is not None:
            module.reconstruction_accuracy(cam, model)
    result = dict(cpu=_common.cpu_model(), baseline=args.baseline, sizes={})
    for n_target in args.sizes:
        row = dict(before=scale.load())
        maps = {}
        for tag, cls in classes.items():
            maps[tag], n_copies = scale.build(cls, model, n_target)
            maps[tag].components_in_box(np.zeros(3), np.ones(3))  # index built, kernels warm
        row["n_components"] = maps["this tree"].n_components_
        row["region_queries_us"] = region_queries(maps, args.queries)
        row["render_depth"] = renders(maps, renderers, args.repeats)
        row["apply_delta"] = deltas(maps, model, n_copies, args.repeats)
        if n_target <= args.accuracy_max:
            where = scale.places(n_copies)
            points = (cam[None] + where[:, None, :]).reshape(-1, 3)
            row["reconstruction_accuracy"] = accuracy(
                maps, metric_modules, points, args.dense_max_gb
            )
        row["after"] = scale.load()
        result["sizes"][str(n_target)] = row
        print(n_target, json.dumps(row), file=sys.stderr, flush=True)
        del maps
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(out)
    print(f"-> {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
