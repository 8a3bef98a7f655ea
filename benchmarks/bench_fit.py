"""Fit time of IHGaussianMixture per frame, against flat EM in the same process.

    python benchmarks/bench_fit.py [--repeats 5]

Single-threaded (BLAS and numba threads set to 1 before numpy is imported),
after a warm-up fit. Data: the shared TUM fr1/xyz frames after a 0.1 m voxel
filter (skipped when ../shared/data is absent; IHGMM_DATA overrides), and the
package's dense synthetic cloud (about 13,000 points after the same filter).
"""

from _common import TUM, shared_data  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from sklearn.mixture import GaussianMixture  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.metrics import coverage_rate, reconstruction_accuracy  # noqa: E402


def tum_clouds():
    from sklearn_ihgmm.depth import depth_to_points, voxel_filter
    from sklearn_ihgmm.io import read_depth_png

    data = shared_data()
    if data is None:
        return []
    paths = sorted((data / "tum_fr1_xyz" / "depth").glob("*.png"))
    return [voxel_filter(depth_to_points(read_depth_png(p), **TUM), 0.1) for p in paths]


def dense_clouds():
    from sklearn_ihgmm.datasets import make_dense_cloud
    from sklearn_ihgmm.depth import voxel_filter

    return [voxel_filter(make_dense_cloud(seed=s), 0.1) for s in range(3)]


def timed(fn, repeats):
    best = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best.append(time.perf_counter() - t)
    return min(best), out


def run(name, clouds, repeats, criteria=("E", "aic", "bic")):
    if not clouds:
        print(f"\n{name}: no data, skipped")
        return
    IHGaussianMixture().fit(clouds[0])  # warm-up: compile or load the numba cache
    print(
        f"\n{name}: {len(clouds)} clouds, median {np.median([len(c) for c in clouds]):.0f} points"
    )
    print(
        f"{'method':<24}{'ms/frame':>10}{'(min-max)':>16}{'K':>7}{'R':>7}{'cover':>7}"
        f"{'bytes %':>9}{'EM/ours':>9}"
    )
    for crit in criteria:
        times, ks, rs, cs, rates, ratios = [], [], [], [], [], []
        for X in clouds:
            t, gmm = timed(lambda: IHGaussianMixture(crit).fit(X), repeats)
            k = gmm.n_components_
            t_em, _ = timed(lambda: _flat_em(X, k), 1)
            times.append(t)
            ks.append(k)
            rs.append(reconstruction_accuracy(X, gmm))
            cs.append(coverage_rate(X, gmm))
            rates.append(k * 10 / (3 * len(X)))
            ratios.append(t_em / t)
        ms = 1e3 * np.array(times)
        spread = f"({ms.min():.1f}-{ms.max():.1f})"
        print(
            f"{'IH-GMM ' + crit:<24}{np.median(ms):>10.2f}{spread:>16}"
            f"{np.mean(ks):>7.1f}{np.mean(rs):>7.3f}{np.mean(cs):>7.3f}"
            f"{100 * np.mean(rates):>9.1f}{np.median(ratios):>9.1f}"
        )


def _flat_em(X, k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GaussianMixture(k, covariance_type="full", random_state=0).fit(X)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    run("TUM fr1/xyz", tum_clouds(), args.repeats)
    run("dense synthetic", dense_clouds(), max(1, args.repeats // 2))


if __name__ == "__main__":
    main()
