"""Where the time of one TUM frame goes, stage by stage.

    python benchmarks/bench_profile.py [--repeats 15]

Single-threaded, after warm-up; every figure is per frame the best of
``--repeats`` calls, then the median over the shared TUM fr1/xyz frames
(skipped when ../shared/data is absent; IHGMM_DATA overrides). The stages:

- ``transform``: ``DepthMapTransformer.transform`` (depth image to voxel means),
  and ``voxel kernel`` its numba kernel alone;
- ``fit``: ``IHGaussianMixture().fit`` of those points, and inside it the
  Euclidean segmentation, the cell ids behind R, and the hierarchy kernel;
- ``end to end``: both, as a user calls them.

Then the fit with parts of the algorithm switched off (no R term, no EM
splits), which bounds what each part costs.
"""


from _common import TUM, best_ms, shared_data, tum_depths  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm._hierarchy import build_hierarchy  # noqa: E402
from sklearn_ihgmm._kernels.voxel import depth_voxel_means, uint16_reciprocal  # noqa: E402
from sklearn_ihgmm.depth import DepthMapTransformer, euclidean_segments  # noqa: E402
from sklearn_ihgmm.metrics import point_cells  # noqa: E402

def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    data = shared_data()
    if data is None:
        print("no shared data: nothing to profile")
        return
    warnings.simplefilter("ignore")  # ConvergenceWarning of the variants
    depths = tum_depths(data)
    transformer = DepthMapTransformer(**TUM).fit(depths[0])
    clouds = [transformer.transform(d) for d in depths]
    IHGaussianMixture().fit(clouds[0])  # warm-up: load the numba cache
    camera = transformer._camera
    pose = np.eye(4)
    rows = {name: [] for name in ("transform", "voxel kernel", "fit", "segmentation",
                                  "R cell ids", "hierarchy kernel", "end to end")}
    for depth, X in zip(depths, clouds):
        gmm = IHGaussianMixture().fit(X)
        segments = euclidean_segments(X, gmm.segment_distance)
        r = args.repeats

        def hierarchy():
            build_hierarchy(X, segments, gmm.criterion_, split_threshold=200,
                            min_samples_leaf=4, reg_covar=1e-6, max_iter=100, tol=1e-3,
                            init="pca", grid_size=0.1, rng=None)

        rows["transform"].append(best_ms(lambda: transformer.transform(depth), r))
        inv_scale = uint16_reciprocal(camera[4]) if depth.dtype == np.uint16 else 0.0
        rows["voxel kernel"].append(best_ms(
            lambda: depth_voxel_means(depth, *camera, pose, False, 0.1, inv_scale, 1), r))
        rows["fit"].append(best_ms(lambda: IHGaussianMixture().fit(X), r))
        rows["segmentation"].append(best_ms(lambda: euclidean_segments(X, 0.3), r))
        rows["R cell ids"].append(best_ms(lambda: point_cells(X, 0.1), r))
        rows["hierarchy kernel"].append(best_ms(hierarchy, r))
        rows["end to end"].append(best_ms(
            lambda: IHGaussianMixture().fit(transformer.transform(depth)), r))
    print(f"TUM fr1/xyz, {len(depths)} frames, median {np.median([len(c) for c in clouds]):.0f}"
          " filtered points; ms per frame (median over frames of the best of "
          f"{args.repeats})")
    for name, values in rows.items():
        print(f"  {name:<18}{np.median(values):8.3f}")
    print("fit with parts switched off (ms per frame, components):")
    for name, params in (("defaults", {}), ("no R (lambda_r=0)", dict(lambda_r=0.0)),
                         ("no EM (split_threshold=0)", dict(split_threshold=0)),
                         ("neither", dict(lambda_r=0.0, split_threshold=0))):
        times, ks = [], []
        for X in clouds:
            times.append(best_ms(lambda: IHGaussianMixture(**params).fit(X), args.repeats))
            ks.append(IHGaussianMixture(**params).fit(X).n_components_)
        print(f"  {name:<27}{np.median(times):8.3f}  K {np.mean(ks):5.1f}")


if __name__ == "__main__":
    main()
