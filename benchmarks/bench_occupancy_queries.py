"""Occupancy queries per second on one thread, against the previous query path.

The map: :func:`bench_occupancy.building_map`, a synthetic building of rooms with
10^5 components (surfaces and free space, as in the fused TUM map). Query sets, in
the map's box:

- ``random``: points uniform in the box, in random order;
- ``along rays``: the samples every 2 cm of random 5 m rays, ray after ray (the
  order a planner's batch comes in);
- ``raycast``: random rays, ``max_range`` 5 m, step 2 cm (rays per second, and the
  samples the march visits per second);
- ``segment_is_free``: random planner edges of 0.2 to 2 m, step 2 cm.

Each is timed (CPU time of this process: one thread, so the load of other processes
counts less) for the package's path and for the previous one (each point's cell
evaluated in the order given, the same grid and rows, below as ``_previous_march``),
interleaved, median of ``--repeats``; both give the same numbers (checked). Also the
candidate lookup alone through the map's own spatial index (``SpatialIndex.near``):
what a query would pay before any evaluation if it used that index.

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_occupancy_queries.py [--quick] [-o out.json]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402, F401  (one thread everywhere; before numpy)
import numpy as np  # noqa: E402
from bench_occupancy import building_map  # noqa: E402

from sklearn_ihgmm._kernels._jit import njit  # noqa: E402
from sklearn_ihgmm.maps.occupancy import GaussianOccupancy  # noqa: E402


@njit(fastmath=False)
def _previous_march(
    origins, directions, lengths, step, mode, below, above,
    origin, cell, dims, starts, items, params, reach2, prior, out,
):  # fmt: skip
    """The query path before cell-ordered points and per-cell ray rows: every sample
    reads its cell's candidates through ``items`` (mode 0: points, 1: raycast, 2:
    segment free)."""
    for r in range(origins.shape[0]):
        length = lengths[r]
        n_steps = int(np.ceil(length / step)) if step > 0.0 and length > 0.0 else 0
        k_step = 0
        lo_t = hi_t = 0.0
        bisecting = False
        n_bisect = 0
        result = np.inf if mode == 1 else 1.0
        t = 0.0
        while True:
            x0 = origins[r, 0] + t * directions[r, 0]
            x1 = origins[r, 1] + t * directions[r, 1]
            x2 = origins[r, 2] + t * directions[r, 2]
            num = 0.5 * prior
            den = prior
            g0 = int(np.floor((x0 - origin[0]) / cell))
            g1 = int(np.floor((x1 - origin[1]) / cell))
            g2 = int(np.floor((x2 - origin[2]) / cell))
            if 0 <= g0 < dims[0] and 0 <= g1 < dims[1] and 0 <= g2 < dims[2]:
                c = (g0 * dims[1] + g1) * dims[2] + g2
                for q in range(starts[c], starts[c + 1]):
                    k = items[q]
                    e0 = x0 - params[k, 0]
                    e1 = x1 - params[k, 1]
                    e2 = x2 - params[k, 2]
                    y0 = params[k, 3] * e0
                    y1 = params[k, 4] * e0 + params[k, 5] * e1
                    y2 = params[k, 6] * e0 + params[k, 7] * e1 + params[k, 8] * e2
                    m = y0 * y0 + y1 * y1 + y2 * y2
                    if m <= reach2:
                        w = params[k, 9] * np.exp(-0.5 * m)
                        den += w
                        num += w * params[k, 10]
            p = num / den
            if mode == 0:
                result = p
                break
            if mode == 1:
                if bisecting:
                    if p > above:
                        hi_t = t
                    else:
                        lo_t = t
                    n_bisect += 1
                    if n_bisect >= 10:
                        result = hi_t
                        break
                    t = 0.5 * (lo_t + hi_t)
                elif p > above:
                    if k_step == 0:
                        result = 0.0
                        break
                    bisecting = True
                    hi_t = t
                    lo_t = (k_step - 1) * step
                    t = 0.5 * (lo_t + hi_t)
                else:
                    if k_step >= n_steps:
                        break
                    k_step += 1
                    t = min(k_step * step, length)
            else:
                if mode == 2 and not p < below:
                    result = 0.0
                    break
                if k_step >= n_steps:
                    break
                k_step += 1
                t = min(k_step * step, length)
        out[r] = result


def previous(occ, origins, directions, lengths, step, mode, below=0.2, above=0.8):
    out = np.empty(origins.shape[0])
    _previous_march(
        origins, directions, lengths, step, mode, below, above, occ._origin, occ._cell,
        occ._dims, occ._starts, occ._items, occ._params, occ.reach**2, occ.prior, out,
    )  # fmt: skip
    return out


def _unit(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def _timed(fns, repeats):
    """Median CPU seconds of each of ``fns``, called in turn ``repeats`` times."""
    times = [[] for _ in fns]
    for _ in range(repeats):
        for f, ts in zip(fns, times):
            c0 = time.process_time()
            f()
            ts.append(time.process_time() - c0)
    return [float(np.median(ts)) for ts in times]


def measure(occ, n_points, n_rays, repeats, seed=1):
    rng = np.random.default_rng(seed)
    lo, hi = occ.means.min(axis=0), occ.means.max(axis=0)
    X = lo + rng.uniform(size=(n_points, 3)) * (hi - lo)
    o = lo + rng.uniform(size=(n_points // 250, 3)) * (hi - lo)
    d = _unit(rng, len(o))
    t = np.arange(250) * 0.02
    R = np.ascontiguousarray((o[:, None] + t[None, :, None] * d[:, None]).reshape(-1, 3))
    ro = lo + rng.uniform(size=(n_rays, 3)) * (hi - lo)
    rd = _unit(rng, n_rays)
    s = lo + rng.uniform(size=(n_rays, 3)) * (hi - lo)
    e = s + _unit(rng, n_rays) * rng.uniform(0.2, 2.0, (n_rays, 1))
    seg_len = np.linalg.norm(e - s, axis=1)
    seg_dir = (e - s) / seg_len[:, None]
    zeros = np.zeros(n_points)
    five = np.full(n_rays, 5.0)
    rows = []
    cases = [
        ("random points", n_points,
         lambda: occ.occupancy(X), lambda: previous(occ, X, X, zeros, 1.0, 0)),
        ("points along rays", n_points,
         lambda: occ.occupancy(R), lambda: previous(occ, R, R, zeros, 1.0, 0)),
        ("raycast (rays)", n_rays,
         lambda: occ.raycast(ro, rd, 5.0), lambda: previous(occ, ro, rd, five, 0.02, 1)),
        ("segment_is_free (edges)", n_rays,
         lambda: occ.segment_is_free(s, e).astype(float),
         lambda: previous(occ, s, seg_dir, seg_len, 0.02, 2)),
    ]  # fmt: skip
    for name, n, new, old in cases:
        a, b = new(), old()  # compiled; the same answers
        assert np.array_equal(a, b), (name, np.max(np.abs(a - b)))
        t_new, t_old = _timed([new, old], repeats)
        row = dict(
            query=name, n=n, per_s=n / t_new, previous_per_s=n / t_old, speedup=t_old / t_new
        )
        if name.startswith("raycast"):
            hit = np.where(np.isfinite(a), a, 5.0)
            row["samples_per_s"] = float(np.sum(np.ceil(hit / 0.02) + 1)) / t_new
        rows.append(row)
        print(
            f"{name:24s} {row['per_s'] / 1e6:6.3f} M/s  previous {row['previous_per_s'] / 1e6:6.3f}"
            f" M/s  x{row['speedup']:.2f}  (load {os.getloadavg()[0]:.1f})",
            flush=True,
        )
    return rows


def spatial_index_lookup(occ, n_points, repeats, seed=2):
    """Candidate lookup alone through the map's spatial index, points per CPU second."""
    from sklearn_ihgmm.maps._index import SpatialIndex

    means, covs = occ.means, occ.covariances
    index = SpatialIndex.build(means, covs, len(means))
    rng = np.random.default_rng(seed)
    lo, hi = means.min(axis=0), means.max(axis=0)
    X = lo + rng.uniform(size=(n_points, 3)) * (hi - lo)
    index.near(means, covs, X[:10], 0.0)
    (t,) = _timed([lambda: index.near(means, covs, X, 0.0)], repeats)
    indptr, _ = index.near(means, covs, X, 0.0)
    out = dict(per_s=n_points / t, candidates_per_query=float(indptr[-1] / n_points))
    print(
        f"SpatialIndex.near lookup alone {out['per_s'] / 1e6:.3f} M/s "
        f"({out['candidates_per_query']:.1f} candidates per point)",
        flush=True,
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries and repeats")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("-o", "--output")
    a = ap.parse_args(argv)
    repeats = 3 if a.quick else a.repeats
    n_points, n_rays = (200_000, 2_000) if a.quick else (1_000_000, 10_000)
    result = dict(cpu=_common.cpu_model(), loadavg_start=os.getloadavg())
    print(f"CPU {result['cpu']}, load {result['loadavg_start']}", flush=True)
    GaussianOccupancy(*building_map(1_000))  # compiled, so the build below is timed alone
    masses, means, covs, free = building_map(100_000)
    t0 = time.perf_counter()
    occ = GaussianOccupancy(masses, means, covs, free)
    result["build_s"] = time.perf_counter() - t0
    result["n_components"] = occ.n_components
    print(f"{occ.n_components:,} components, grid built in {result['build_s']:.2f} s")
    result["queries"] = measure(occ, n_points, n_rays, repeats)
    result["spatial_index"] = spatial_index_lookup(occ, n_points // 5, repeats)
    result["loadavg_end"] = os.getloadavg()
    print(f"load at the end {result['loadavg_end']}")
    if a.output:
        Path(a.output).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
