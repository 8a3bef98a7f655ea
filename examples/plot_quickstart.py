"""
Quick start: a depth image to a Gaussian mixture
================================================

Render a depth frame of the built-in synthetic room (no download), compress it with
a pipeline of the pretreatment transformer and the IH-GMM estimator, and look at
what the mixture costs and how well it covers the points.
"""

import matplotlib.pyplot as plt
import numpy as np
from sklearn.pipeline import make_pipeline

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.metrics import compression_rate, coverage_rate, reconstruction_accuracy

seq = make_depth_sequence(1, seed=0)
depth = seq.depth[0]  # uint16 millimetres, 0 = no measurement

pipe = make_pipeline(
    DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale),
    IHGaussianMixture(),
)
pipe.fit(depth)
points = pipe[0].transform(depth)  # the voxel-filtered cloud the mixture models
gmm = pipe[-1]

print(f"valid pixels     {np.count_nonzero(depth)}")
print(f"filtered points  {len(points)}")
print(f"components       {gmm.n_components_} in {gmm.n_segments_} segments")
print(f"R                {reconstruction_accuracy(points, gmm):.3f}")
print(f"coverage         {coverage_rate(points, gmm):.3f}")
print(f"bytes            {100 * compression_rate(points, gmm):.1f} % of the points'")

# %%
# Each point coloured by the component that explains it best, seen from above.
labels = pipe.predict(depth)
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
ax0.imshow(np.where(depth > 0, depth / seq.depth_scale, np.nan), cmap="viridis")
ax0.set_title("depth (m)")
ax1.scatter(points[:, 0], points[:, 2], c=labels % 20, cmap="tab20", s=4)
ax1.set_xlabel("x (m)")
ax1.set_ylabel("z (m)")
ax1.set_title(f"{gmm.n_components_} components")
fig.tight_layout()
