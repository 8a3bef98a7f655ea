"""What the viewer's level of detail keeps of a real map: mass, surface covered, likelihood.

Fits each of the TUM fr1/xyz frames (``--frames``) and stacks their mixtures, posed,
into one map that merges nothing (a fused :class:`GaussianMixtureMap` of these frames
holds under a hundred components: nothing to reduce), then for each budget in
``--budgets`` draws it with ``level_of_detail="merge"`` (neighbours moment-matched per
cell) and ``"heaviest"`` (the largest weights only), and reports, against the frames'
own measured points (``--points`` of them, sampled evenly):

- ``mass``: the share of the map's mass drawn;
- ``covered``: the share of measured points within 2 sigma (Mahalanobis) of a drawn
  Gaussian: where the picture shows something, as a splat is visible to about 2 sigma;
- ``loglik``: the points' mean log-likelihood under the drawn mixture (renormalised),
  beside that of the whole map.

    python benchmarks/bench_viewer_lod.py --frames 30 --budgets 1000 300 100
"""

import argparse
import os
import time

import _common
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm._checks import mixture_arrays
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.io import read_tum_folder
from sklearn_ihgmm.viewer import merge_to_budget


def scores(points, weights, means, covs, chunk=256):
    """Per point: the least Mahalanobis distance to a component, the log-density."""
    w = weights / weights.sum()
    L = np.linalg.cholesky(covs)
    log_det = 2 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(1)
    best = np.full(len(points), np.inf)
    logp = np.full(len(points), -np.inf)
    for start in range(0, len(means), chunk):
        sl = slice(start, start + chunk)
        d = points[:, None, :] - means[None, sl]  # (n, k, 3)
        y = np.linalg.solve(L[None, sl], d[..., None])[..., 0]
        m2 = np.einsum("nki,nki->nk", y, y)
        best = np.minimum(best, np.sqrt(m2.min(1)))
        lp = np.log(w[sl]) - 0.5 * (m2 + log_det[sl] + 3 * np.log(2 * np.pi))
        logp = np.logaddexp(logp, np.logaddexp.reduce(lp, axis=1))
    return best, logp


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--budgets", type=int, nargs="+", default=[1000, 300, 100])
    parser.add_argument("--points", type=int, default=20_000)
    args = parser.parse_args()
    data = _common.shared_data()
    if data is None:
        raise SystemExit("needs ../shared/data (or $IHGMM_DATA)")
    print(f"CPU: {_common.cpu_model()}; load average {os.getloadavg()}")
    frames = read_tum_folder(data / "tum_fr1_xyz", max_frames=args.frames)
    camera = Intrinsics.preset("tum_fr1")
    parts, clouds = [], []
    for f in frames:
        points = DepthMapTransformer.from_intrinsics(camera).fit_transform(f.depth)
        parts.append(mixture_arrays(IHGaussianMixture().fit(points).apply_pose(f.pose)))
        parts[-1] = (parts[-1][0] * len(points),) + parts[-1][1:]  # a frame's mass: its points
        clouds.append(points @ f.pose[:3, :3].T + f.pose[:3, 3])
    cloud = np.concatenate(clouds)
    cloud = cloud[:: max(1, len(cloud) // args.points)]
    w, mu, cov = (np.concatenate(a) for a in zip(*parts))
    n = len(w)
    print(f"{len(frames)} frames: {n} components stacked; {len(cloud)} measured points")
    _, full_logp = scores(cloud, w, mu, cov)
    print(f"{'budget':>7} {'lod':>9} {'drawn':>6} {'mass':>6} {'covered':>8} {'loglik':>7} "
          f"{'(all)':>7} {'ms':>6}")  # fmt: skip
    full_best, _ = scores(cloud, w, mu, cov)
    print(f"{n:>7} {'none':>9} {n:>6} {1:>6.3f} {np.mean(full_best <= 2):>8.3f} "
          f"{full_logp.mean():>7.2f} {full_logp.mean():>7.2f} {0:>6}")  # fmt: skip
    for budget in args.budgets:
        start = time.perf_counter()
        mw, mm, mc, _, _ = merge_to_budget(w, mu, cov, budget)
        merge_ms = 1e3 * (time.perf_counter() - start)
        heavy = np.argsort(-w, kind="stable")[:budget]
        for lod, (lw, lm, lc), ms in [
            ("merge", (mw, mm, mc), merge_ms),
            ("heaviest", (w[heavy], mu[heavy], cov[heavy]), 0.0),
        ]:
            best, logp = scores(cloud, lw, lm, lc)
            print(f"{budget:>7} {lod:>9} {len(lw):>6} {lw.sum() / w.sum():>6.3f} "
                  f"{np.mean(best <= 2):>8.3f} {logp.mean():>7.2f} {full_logp.mean():>7.2f} "
                  f"{ms:>6.0f}")  # fmt: skip
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
