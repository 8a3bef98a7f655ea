"""The map at building scale: ``add`` and region queries against the map's size; JSON out.

One real TUM fr1/xyz frame's model (``IHGaussianMixture()`` on its 0.1 m voxel-filtered
camera-frame points) is copied to places on a lattice 4 m apart, so that no copy
reaches another, into maps of 10^3, 10^4, 10^5 and 10^6 components (one
``add_components`` of all copies: the same components as adding them one by one,
since the components of one frame never merge with each other). Then, one thread, in
one process:

- ``add`` of the frame at a new place (nothing merges: the map grows by the frame) and
  at a place the map holds (every component is tested against its copy), median over
  ``--repeats`` adds, interleaved over the maps of every size; then, at each size up to
  ``--baseline-max`` components, interleaved with the same adds into the same map of the
  package before the index (the commit ``--baseline``, loaded from git beside this one);
- the candidate search of one ``add`` alone: the map's grid against today's brute
  force over every pair and against ``scipy.spatial.cKDTree`` built on the map's means
  per frame (``query_ball_point`` at each new component's reach, then the same exact
  test);
- the memory of the map with its index (the arrays' bytes, and tracemalloc's peak
  while the map is built), per component;
- region queries at every size: ``components_in_box``, ``crop`` and
  ``components_near`` for a 1 m box (a 0.5 m radius) centred on a random component,
  median over ``--queries`` boxes, against numpy's brute force and a prebuilt cKDTree.

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_map_scale.py [--sizes 1000 10000 100000 1000000]
        [--repeats 30] [--fusion-sequences] [-o benchmarks/results/map_scale.json]

``--queries-only`` builds the maps and times the region queries only.
``--fusion-sequences`` also builds the maps of every sequence and candidate of
``bench_fusion.py`` three ways (indexed, unindexed, the baseline package) and compares
their arrays and digests bit for bit (``--sizes 0``: only that).
"""

import argparse
import importlib
import inspect
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import _common  # noqa: F401  (one thread everywhere; before numpy)
import numpy as np

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import DepthMapTransformer

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
SPACING = 4.0  # metres between the places of the copies


def frame_model(data):
    """The model of the first TUM fr1/xyz frame, in its camera frame."""
    depth = _common.tum_depths(data)[0]
    cam = DepthMapTransformer.from_intrinsics(Intrinsics.preset("tum_fr1")).fit_transform(depth)
    return IHGaussianMixture().fit(cam)


def places(count, start=0):
    """``count`` lattice points 4 m apart (a cube of them), from the ``start``-th on."""
    side = 128  # 128^2 places per layer: 2 million places in 128 layers
    k = np.arange(start, start + count)
    return SPACING * np.stack([k % side, (k // side) % side, k // (side * side)], axis=1)


def copies(model, where):
    """(masses, means, covs) of the model's copies at the places ``where``."""
    n = model.n_components_
    masses = np.tile(np.asarray(model.leaf_sizes_, dtype=float), where.shape[0])
    means = (model.means_[None] + where[:, None, :]).reshape(-1, 3)
    covs = np.tile(model.covariances_, (where.shape[0], 1, 1))
    return masses, np.ascontiguousarray(means), covs.reshape(-1, 3, 3), n


def moved(model, offset):
    """The model translated by ``offset`` (a fitted estimator, leaf sizes kept)."""
    pose = np.eye(4)
    pose[:3, 3] = offset
    return model.apply_pose(pose)


def load_baseline(ref):
    """The package at git ``ref``, imported as ``sklearn_ihgmm_base`` (a copy in a
    temporary folder), or None when git cannot give it."""
    tmp = Path(tempfile.mkdtemp(prefix="ihgmm_base_"))
    try:
        blob = subprocess.run(
            ["git", "-C", str(REPO), "archive", ref, "sklearn_ihgmm"],
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=blob, check=True)
    (tmp / "sklearn_ihgmm").rename(tmp / "sklearn_ihgmm_base")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("sklearn_ihgmm_base.fusion").GaussianMixtureMap


def build(cls, model, n_target):
    """A map of about ``n_target`` components: copies of the model 4 m apart."""
    n_copies = max(1, int(round(n_target / model.n_components_)))
    masses, means, covs, _ = copies(model, places(n_copies))
    gmap = cls()
    gmap.add_components(masses, means, covs)
    return gmap, n_copies


def load():
    return dict(cpu=_common.cpu_model(), load=list(os.getloadavg()))


def time_adds(maps, model, first_place, repeats, seen):
    """Median ms of ``add`` per map, interleaved: the frame at new places (or at the
    places the map holds, ``seen``)."""
    times = {name: [] for name in maps}
    for r in range(repeats):
        where = places(1, r if seen else first_place + r)[0]
        frame = moved(model, where)
        for name, gmap in maps.items():
            start = time.perf_counter()
            gmap.add(frame)
            times[name].append(time.perf_counter() - start)
    return {name: 1e3 * float(np.median(t)) for name, t in times.items()}


def candidate_search(gmap, model, where, repeats):
    """ms of the candidate search of one add: the grid, brute force, cKDTree per frame."""
    from scipy.spatial import cKDTree

    from sklearn_ihgmm._kernels.fusion import candidate_pairs

    frame = moved(model, where)
    means = np.ascontiguousarray(frame.means_)
    covs = np.ascontiguousarray(frame.covariances_)
    t = gmap._bhattacharyya_threshold()
    m_means, m_covs = gmap._means, gmap._covs
    n = m_means.shape[0]
    index = gmap._spatial_index()
    tr_new = np.trace(covs, axis1=1, axis2=2)
    f = np.sqrt(4.0 * t * (1 + 1e-9)) * (1 + 1e-9)

    def grid():
        return index.pairs(m_means, m_covs, means, covs, t)

    def brute():
        return candidate_pairs(means, covs, m_means, m_covs, t)

    def kdtree():
        tree = cKDTree(m_means)
        s_max = np.sqrt(np.trace(m_covs, axis1=1, axis2=2).max())
        found = tree.query_ball_point(means, f * (np.sqrt(tr_new) + s_max))
        out = []
        for j, rows in enumerate(found):
            rows = np.sort(np.asarray(rows, dtype=np.int64))
            d2 = ((m_means[rows] - means[j]) ** 2).sum(axis=1)
            tr = np.trace(m_covs[rows], axis1=1, axis2=2)
            out.append(rows[~(d2 > 4.0 * t * (tr_new[j] + tr) * (1 + 1e-9))])
        return out

    grid(), brute(), kdtree()  # compiled, warm
    times = {"grid": [], "brute force": [], "cKDTree per frame": []}
    for _ in range(repeats):
        for name, fn in (("grid", grid), ("brute force", brute), ("cKDTree per frame", kdtree)):
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return dict(n_components=n, **{k: 1e3 * float(np.median(v)) for k, v in times.items()})


def region_queries(gmap, n_queries, seed=0):
    """Median microseconds of the region queries of a 1 m box, and the brute force."""
    from scipy.spatial import cKDTree

    means, covs = gmap._means, gmap._covs
    rng = np.random.default_rng(seed)
    centres = means[rng.integers(0, means.shape[0], n_queries)]
    ext = 3.0 * np.sqrt(np.diagonal(covs, axis1=1, axis2=2))
    tree = cKDTree(means)
    reach = 0.5 * np.sqrt(3.0) + np.sqrt(3.0) * ext.max()

    def brute(lo, hi):
        return np.flatnonzero(np.all((means - ext <= hi) & (means + ext >= lo), axis=1))

    def kd(lo, hi):
        rows = np.sort(np.asarray(tree.query_ball_point(0.5 * (lo + hi), reach), dtype=np.int64))
        keep = np.all((means[rows] - ext[rows] <= hi) & (means[rows] + ext[rows] >= lo), axis=1)
        return rows[keep]

    calls = {
        "components_in_box": lambda lo, hi: gmap.components_in_box(lo, hi),
        "crop": lambda lo, hi: gmap.crop(lo, hi),
        "components_near": lambda lo, hi: gmap.components_near(0.5 * (lo + hi), 0.5),
        "numpy brute force (box)": brute,
        "cKDTree prebuilt (box)": kd,
    }
    times = {k: [] for k in calls}
    found = []
    for c in centres:
        lo, hi = c - 0.5, c + 0.5
        for name, fn in calls.items():
            fn(lo, hi)  # warm
            start = time.perf_counter()
            fn(lo, hi)
            times[name].append(time.perf_counter() - start)
        found.append(gmap.components_in_box(lo, hi).shape[0])
    out = {k: 1e6 * float(np.median(v)) for k, v in times.items()}
    out["components_found_median"] = float(np.median(found))
    return out


def memory(gmap):
    """Bytes of the map's arrays and of its index, per component."""
    n = gmap.n_components_
    map_bytes = sum(a.nbytes for a in gmap._buffers.values())
    index_bytes = gmap._spatial_index().nbytes
    return dict(
        n_components=n,
        map_bytes_per_component=map_bytes / n,
        index_bytes_per_component=index_bytes / n,
        total_bytes_per_component=(map_bytes + index_bytes) / n,
    )


def fusion_sequences(data, Base):
    """Maps of every sequence and candidate of ``bench_fusion.py``: indexed, unindexed
    (every pair tested) and the baseline package's, compared bit for bit."""
    import bench_fusion

    from sklearn_ihgmm.maps import GaussianMixtureMap

    out = {}
    for name, loader in bench_fusion.DATASETS.items():
        if data is None and name != "synthetic_room_100":
            continue
        models, poses, _ = loader(data)
        posed = [m.apply_pose(p) for m, p in zip(models, poses)]
        for label, kwargs in bench_fusion.CANDIDATES:
            maps = {
                "indexed": GaussianMixtureMap(**kwargs),
                "unindexed": GaussianMixtureMap(**kwargs),
            }
            maps["unindexed"]._use_index = False
            if Base is not None and set(kwargs) <= set(inspect.signature(Base).parameters):
                maps["baseline"] = Base(**kwargs)  # (a parameter newer than it: no row)
            for model in posed:
                for gmap in maps.values():
                    gmap.add(model)
            ref = maps["indexed"]
            same = {
                other: all(
                    np.array_equal(getattr(ref, a), getattr(gmap, a))
                    for a in ("masses_", "means_", "covariances_", "weights_")
                )
                and ref._digests[ref.version_] == gmap._digests[gmap.version_]
                for other, gmap in maps.items()
                if other != "indexed"
            }
            out[f"{name}: {label}"] = dict(
                frames=len(posed), components=ref.n_components_, merged=ref.n_merged_, **same
            )
            print(name, label, out[f"{name}: {label}"], file=sys.stderr, flush=True)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    parser.add_argument("--repeats", type=int, default=30, help="adds per size (median)")
    parser.add_argument("--queries", type=int, default=200, help="region queries (median)")
    parser.add_argument("--baseline", default="3fc1258", help="git ref of the package before")
    parser.add_argument(
        "--baseline-max", type=int, default=100000, help="largest map the baseline adds to"
    )
    parser.add_argument(
        "--queries-only",
        action="store_true",
        help="only the maps, their memory and the region queries (no adds, no baseline)",
    )
    parser.add_argument(
        "--fusion-sequences",
        action="store_true",
        help="also compare the maps of bench_fusion.py's sequences bit for bit",
    )
    parser.add_argument("-o", "--output", default=str(ROOT / "results" / "map_scale.json"))
    args = parser.parse_args(argv)
    data = _common.shared_data()
    if data is None:
        print("shared TUM frames not found: nothing to measure", file=sys.stderr)
        return 1
    from sklearn_ihgmm.maps import GaussianMixtureMap

    Base = load_baseline(args.baseline) if args.baseline and not args.queries_only else None
    model = frame_model(data)
    result = dict(
        cpu=_common.cpu_model(),
        python=platform.python_version(),
        frame_components=model.n_components_,
        baseline=args.baseline if Base is not None else None,
        command=" ".join(
            ["python", "benchmarks/bench_map_scale.py"]
            + (argv if argv is not None else sys.argv[1:])
        ),
        sizes={},
    )
    warm = GaussianMixtureMap().add(model).add(model)  # compile the kernels once
    warm.components_in_box(np.zeros(3), np.ones(3))
    if Base is not None:
        Base().add(model).add(model)
    sizes = [n for n in args.sizes if n > 0]
    maps, baselines, first_place = {}, {}, {}
    for n_target in sizes:
        row = dict(before=load())
        tracemalloc.start()
        gmap, n_copies = build(GaussianMixtureMap, model, n_target)
        gmap._spatial_index()
        current, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        row["tracemalloc_bytes_per_component"] = dict(
            held=current / gmap.n_components_, peak_while_built=peak / gmap.n_components_
        )
        row["memory"] = memory(gmap)
        row["n_components"] = gmap.n_components_
        maps[n_target], first_place[n_target] = gmap, n_copies
        if Base is not None and n_target <= args.baseline_max:
            baselines[n_target] = build(Base, model, n_target)[0]
        result["sizes"][str(n_target)] = row
    # add into maps of every size, interleaved (the index only: the ratios of the issue)
    adds = ((False, "add_new_place_ms"), (True, "add_seen_place_ms"))
    for seen, key in () if args.queries_only else adds:
        times = {n: [] for n in sizes}
        for r in range(args.repeats):
            for n in sizes:
                where = places(1, r if seen else first_place[n] + r)[0]
                frame = moved(model, where)
                start = time.perf_counter()
                maps[n].add(frame)
                times[n].append(time.perf_counter() - start)
        for n in sizes:
            result["sizes"][str(n)][key] = 1e3 * float(np.median(times[n]))
    # against the package before the index, interleaved at each size, on fresh maps
    for n, base in baselines.items():
        pair = {"indexed": build(GaussianMixtureMap, model, n)[0], "baseline": base}
        pair["indexed"]._spatial_index()
        offset = first_place[n] + args.repeats
        result["sizes"][str(n)]["vs_baseline_add_new_place_ms"] = time_adds(
            pair, model, offset, args.repeats, seen=False
        )
        result["sizes"][str(n)]["vs_baseline_add_seen_place_ms"] = time_adds(
            pair, model, offset, args.repeats, seen=True
        )
        del base, pair
    baselines.clear()
    for n in sizes:
        row = result["sizes"][str(n)]
        if not args.queries_only:
            row["candidate_search_ms"] = candidate_search(
                maps[n], model, places(1, first_place[n] + 3 * args.repeats)[0], args.repeats
            )
        row["region_queries_us"] = region_queries(maps[n], args.queries)
        row["after"] = load()
        print(n, json.dumps(row), file=sys.stderr, flush=True)
    if args.fusion_sequences:
        result["fusion_sequences_bit_for_bit"] = fusion_sequences(data, Base)
    rows = result["sizes"]
    if rows and not args.queries_only:
        first = rows[str(sizes[0])]
        result["add_ratio_to_smallest"] = {
            key: {k: v[key] / first[key] for k, v in rows.items()}
            for key in ("add_new_place_ms", "add_seen_place_ms")
        }
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1, default=float))
    tmp.replace(out)
    print(f"-> {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
