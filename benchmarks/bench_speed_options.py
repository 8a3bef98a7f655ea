"""What the speed options cost in accuracy: pixel_stride and max_iter on TUM frames.

    python benchmarks/bench_speed_options.py [--repeats 5]

Single-threaded, after warm-up; per frame the best of ``--repeats`` calls,
then the median over the shared TUM fr1/xyz frames (skipped when
../shared/data is absent; IHGMM_DATA overrides). For each setting: the time
from depth image to mixture (end to end) and of the fit alone, the mean
number of components, and the mean R of the mixture against the voxel means
of the full image (every pixel), so that a stride is charged for what it
does not read.
"""

from _common import TUM, best_ms, shared_data, tum_depths  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.depth import DepthMapTransformer  # noqa: E402
from sklearn_ihgmm.metrics import reconstruction_accuracy  # noqa: E402


def measure(depths, full, transformer_params, estimator_params, repeats):
    """(e2e ms, fit ms, K, R against the full image's voxel means), over the frames."""
    transformer = DepthMapTransformer(**TUM, **transformer_params).fit(depths[0])
    e2e, fit, ks, rs = [], [], [], []
    for depth, X_full in zip(depths, full):
        X = transformer.transform(depth)
        gmm = IHGaussianMixture(**estimator_params).fit(X)
        e2e.append(
            best_ms(
                lambda: IHGaussianMixture(**estimator_params).fit(transformer.transform(depth)),
                repeats,
            )
        )
        fit.append(best_ms(lambda: IHGaussianMixture(**estimator_params).fit(X), repeats))
        ks.append(gmm.n_components_)
        rs.append(reconstruction_accuracy(X_full, gmm, grid_size=0.1))
    return np.median(e2e), np.median(fit), np.mean(ks), np.mean(rs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    data = shared_data()
    if data is None:
        print("no shared data: nothing to measure")
        return
    warnings.simplefilter("ignore")  # ConvergenceWarning with a small max_iter
    depths = tum_depths(data)
    full = [DepthMapTransformer(**TUM).fit_transform(d) for d in depths]
    IHGaussianMixture().fit(full[0])  # warm-up: load the numba cache
    DepthMapTransformer(**TUM, pixel_stride=2).fit_transform(depths[0])
    print(
        f"TUM fr1/xyz, {len(depths)} frames; ms per frame (median over frames of the best "
        f"of {args.repeats}); R against the full image's voxel means"
    )
    print(f"  {'setting':<22}{'e2e ms':>8}{'fit ms':>8}{'K':>7}{'R':>8}{'R change':>10}")
    rows = [("defaults", {}, {})]
    rows += [(f"pixel_stride={s}", {"pixel_stride": s}, {}) for s in (2, 3, 4, 8)]
    rows += [(f"max_iter={m}", {}, {"max_iter": m}) for m in (20, 10, 5, 2)]
    base_r = None
    for name, t_params, e_params in rows:
        e2e, fit, k, r = measure(depths, full, t_params, e_params, args.repeats)
        base_r = r if base_r is None else base_r
        print(f"  {name:<22}{e2e:8.3f}{fit:8.3f}{k:7.1f}{r:8.4f}{r - base_r:+10.4f}")


if __name__ == "__main__":
    main()
