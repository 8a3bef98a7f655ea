"""
The hierarchy, coarse to fine
=============================

IH-GMM builds a binary tree per Euclidean segment: each node is split in two (by
K-means while it holds more than ``split_threshold`` points, by K-means and EM below
that) and the split is kept only when the criterion prefers the two halves. The
leaves are the components.

``lambda_c`` is the price of a component in the paper's index ``E``. It moves the bar
that every split has to clear, not the splits themselves (the K-means and EM results
of a node do not depend on it), so a fit with a larger ``lambda_c`` is the same tree
pruned higher up. Fitting one frame with ``lambda_c`` = 5000, 1500, 500 and 150 (the
default) therefore shows the hierarchy as it splits the scene, from the root towards
the leaves.
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, Intrinsics, depth_to_points
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.fusion import merge_moments
from sklearn_ihgmm.metrics import reconstruction_accuracy

seq = make_depth_sequence(1, seed=0)
camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
depth = seq.depth[0]
points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)

levels = [5000.0, 1500.0, 500.0, 150.0]
fits = [IHGaussianMixture(lambda_c=lc).fit(points) for lc in levels]
for lc, gmm in zip(levels, fits):
    print(
        f"lambda_c {lc:>6.0f}: {gmm.n_components_:>3} components, deepest leaf at "
        f"depth {gmm.leaf_depths_.max()}, R {reconstruction_accuracy(points, gmm):.3f}"
    )

# %%
# Each panel colours every valid pixel by the component that explains its 3-D point
# best (:meth:`~sklearn_ihgmm.IHGaussianMixture.predict` on the full-resolution
# back-projection): the root first, then the tree's cuts at growing depth.
valid = depth > 0
pixels = depth_to_points(
    depth, camera.fx, camera.fy, camera.cx, camera.cy, camera.depth_scale
)  # one row per valid pixel, row-major
colours = plt.get_cmap("tab20")
fig, axes = plt.subplots(1, 4, figsize=(16, 3.4), constrained_layout=True)
for ax, lc, gmm in zip(axes, levels, fits):
    image = np.full(depth.shape, np.nan)
    image[valid] = gmm.predict(pixels) % 20
    ax.imshow(image, cmap=colours, vmin=0, vmax=20, interpolation="nearest")
    ax.set_title(
        f"lambda_c = {lc:g}: {gmm.n_components_} component{'' if gmm.n_components_ == 1 else 's'}"
    )
    ax.set_axis_off()
fig.suptitle("coarse to fine: one frame of the synthetic room, pixels by component")

# %%
# The fits really are nested: every component of a coarser fit is the moment-matched
# merge of the finer fit's components that lie in it (same point count, same mean,
# same covariance up to ``reg_covar``).


def nested(coarse, fine):
    d2 = np.stack(
        [
            np.einsum("ni,ij,nj->n", fine.means_ - m, p, fine.means_ - m)
            for m, p in zip(coarse.means_, coarse.precisions_)
        ],
        axis=1,
    )
    owner = d2.argmin(axis=1)  # the coarse component each fine component lies in
    eye = coarse.reg_covar * np.eye(3)
    for k in range(coarse.n_components_):
        js = owner == k
        mass, mean, cov = merge_moments(
            fine.leaf_sizes_[js], fine.means_[js], fine.covariances_[js] - eye
        )
        if not (
            mass == coarse.leaf_sizes_[k]
            and np.allclose(mean, coarse.means_[k])
            and np.allclose(cov + eye, coarse.covariances_[k])
        ):
            return False
    return True


for (lc0, coarse), (lc1, fine) in zip(zip(levels, fits), zip(levels[1:], fits[1:])):
    print(f"lambda_c {lc0:g} is a pruned copy of lambda_c {lc1:g}: {nested(coarse, fine)}")

# %%
# How deep the default fit goes: the number of leaves at each depth of the tree
# (depth 0 is a whole segment).
gmm = fits[-1]
fig, ax = plt.subplots(figsize=(5, 3))
ax.bar(*np.unique(gmm.leaf_depths_, return_counts=True))
ax.set_xlabel("leaf depth")
ax.set_ylabel("components")
ax.set_title(f"{gmm.n_components_} components in {gmm.n_segments_} segment(s)")
fig.tight_layout()
