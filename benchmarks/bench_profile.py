"""Where the time of one TUM frame goes, stage by stage.

    python benchmarks/bench_profile.py [--repeats 15]

Single-threaded, after warm-up; every figure is per frame the best of
``--repeats`` calls, then the median over the shared TUM fr1/xyz frames
(skipped when ../shared/data is absent; IHGMM_DATA overrides). The stages:

- ``transform``: ``DepthMapTransformer.transform`` (depth image to voxel means),
  and ``voxel kernel`` its numba kernel alone;
- ``fit``: ``IHGaussianMixture().fit`` of those points, and inside it the
  Euclidean segmentation, the cell ids behind R, and the hierarchy kernel;
- ``end to end``: both, as a user calls them; ``pipeline fit``:
  ``make_pipeline(DepthMapTransformer(...), IHGaussianMixture()).fit(depth)``,
  and ``no-op pipeline`` scikit-learn's own cost of a two-step ``Pipeline.fit``;
  both also in ``sklearn.config_context(skip_parameter_validation=True)``;
- the least work of each stage, in the same process (``speed_of_light.py``): the
  plain one-pass voxel kernel, one EM sweep and one 2-means sweep over the
  frame's filtered points; the report ends with each stage's ratio to them.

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
from sklearn import config_context  # noqa: E402
from sklearn.base import BaseEstimator, TransformerMixin  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402

import speed_of_light as sol  # noqa: E402


class _NoOp(TransformerMixin, BaseEstimator):
    def fit(self, X, y=None):
        return self

    def transform(self, X):
        return X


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
    pipe = make_pipeline(DepthMapTransformer(**TUM), IHGaussianMixture()).fit(depths[0])
    noop = make_pipeline(_NoOp(), _NoOp())
    rows = {
        name: []
        for name in (
            "transform",
            "voxel kernel",
            "fit",
            "segmentation",
            "R cell ids",
            "hierarchy kernel",
            "end to end",
            "pipeline fit",
            "no-op pipeline",
            "end to end, skip validation",
            "pipeline fit, skip validation",
            "plain voxel kernel",
            "EM sweep",
            "2-means sweep",
        )
    }
    for depth, X in zip(depths, clouds):
        gmm = IHGaussianMixture().fit(X)
        segments = euclidean_segments(X, gmm.segment_distance)
        r = args.repeats

        def hierarchy():
            build_hierarchy(
                X,
                segments,
                gmm.criterion_,
                split_threshold=200,
                min_samples_leaf=4,
                reg_covar=1e-6,
                max_iter=100,
                tol=1e-3,
                init="pca",
                grid_size=0.1,
                rng=None,
            )

        rows["transform"].append(best_ms(lambda: transformer.transform(depth), r))
        inv_scale = uint16_reciprocal(camera[4]) if depth.dtype == np.uint16 else 0.0
        rows["voxel kernel"].append(
            best_ms(lambda: depth_voxel_means(depth, *camera, pose, False, 0.1, inv_scale, 1)[0], r)
        )
        rows["fit"].append(best_ms(lambda: IHGaussianMixture().fit(X), r))
        rows["segmentation"].append(best_ms(lambda: euclidean_segments(X, 0.3), r))
        rows["R cell ids"].append(best_ms(lambda: point_cells(X, 0.1), r))
        rows["hierarchy kernel"].append(best_ms(hierarchy, r))
        rows["end to end"].append(
            best_ms(lambda: IHGaussianMixture().fit(transformer.transform(depth)), r)
        )
        rows["pipeline fit"].append(best_ms(lambda: pipe.fit(depth), r))
        rows["no-op pipeline"].append(best_ms(lambda: noop.fit(depth), r))
        with config_context(skip_parameter_validation=True):  # scikit-learn's public switch
            rows["end to end, skip validation"].append(
                best_ms(lambda: IHGaussianMixture().fit(transformer.transform(depth)), r)
            )
            rows["pipeline fit, skip validation"].append(best_ms(lambda: pipe.fit(depth), r))
        rows["plain voxel kernel"].append(
            best_ms(lambda: sol.plain_voxel_means(depth, *camera[:5], 0.1), r)
        )
        start = sol.sweep_inputs(X)
        rows["EM sweep"].append(best_ms(lambda: sol.em_sweep(X, *start), r))
        rows["2-means sweep"].append(best_ms(lambda: sol.two_means_sweep(X, start[1]), r))
    print(
        f"TUM fr1/xyz, {len(depths)} frames, median {np.median([len(c) for c in clouds]):.0f}"
        " filtered points; ms per frame (median over frames of the best of "
        f"{args.repeats})"
    )
    for name, values in rows.items():
        print(f"  {name:<30}{np.median(values):8.3f}")
    ratio = {name: np.array(v) for name, v in rows.items()}
    print("from the least work (per frame, median over frames):")
    print(
        f"  transform / plain voxel kernel     "
        f"{np.median(ratio['transform'] / ratio['plain voxel kernel']):6.2f}"
    )
    print(
        f"  voxel kernel / plain voxel kernel  "
        f"{np.median(ratio['voxel kernel'] / ratio['plain voxel kernel']):6.2f}"
    )
    em = np.median(ratio["fit"] / ratio["EM sweep"])
    print(f"  fit / EM sweep                     {em:6.1f}")
    print(
        f"  fit / 2-means sweep                "
        f"{np.median(ratio['fit'] / ratio['2-means sweep']):6.1f}"
    )
    print(
        f"  pipeline fit - end to end, ms      "
        f"{np.median(ratio['pipeline fit'] - ratio['end to end']):+6.3f}"
        f"  (no-op pipeline {np.median(ratio['no-op pipeline']):.3f} ms)"
    )
    rest = ratio["pipeline fit"] - ratio["end to end"] - ratio["no-op pipeline"]
    print(f"  ... - no-op pipeline, ms           {np.median(rest):+6.3f}")
    skip = ratio["pipeline fit, skip validation"] - ratio["end to end, skip validation"]
    print(f"  the same, skip validation, ms      {np.median(skip):+6.3f}")
    print("fit with parts switched off (ms per frame, components):")
    for name, params in (
        ("defaults", {}),
        ("no R (lambda_r=0)", dict(lambda_r=0.0)),
        ("no EM (split_threshold=0)", dict(split_threshold=0)),
        ("neither", dict(lambda_r=0.0, split_threshold=0)),
    ):
        times, ks = [], []
        for X in clouds:
            times.append(best_ms(lambda: IHGaussianMixture(**params).fit(X), args.repeats))
            ks.append(IHGaussianMixture(**params).fit(X).n_components_)
        print(f"  {name:<27}{np.median(times):8.3f}  K {np.mean(ks):5.1f}")


if __name__ == "__main__":
    main()
