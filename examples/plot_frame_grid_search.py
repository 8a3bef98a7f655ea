"""
Choosing the lambda weights over many frames
============================================

A robot streams frames; it needs one setting for all of them. ``FrameGridSearch``
fits every setting to every frame and keeps the most accurate one (mean R) whose
mixtures stay within a byte budget -- here 20 % of the filtered points' bytes.
"""

import matplotlib.pyplot as plt
from sklearn.pipeline import make_pipeline

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.model_selection import FrameGridSearch

seq = make_depth_sequence(4, seed=2)
pipe = make_pipeline(
    DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale),
    IHGaussianMixture(),
)
grid = {
    "ihgaussianmixture__lambda_c": [50.0, 150.0, 400.0],
    "ihgaussianmixture__lambda_r": [50.0, 100.0, 200.0],
}
search = FrameGridSearch(pipe, grid, max_compression=0.20).fit(seq.depth)

res = search.cv_results_
print(f"{'lambda_c':>9} {'lambda_r':>9} {'mean R':>7} {'bytes %':>8} {'comps':>6} {'rank':>5}")
for p, r, c, k, rank in zip(
    res["params"],
    res["mean_score"],
    res["mean_compression"],
    res["mean_n_components"],
    res["rank_score"],
):
    print(
        f"{p['ihgaussianmixture__lambda_c']:>9.0f} {p['ihgaussianmixture__lambda_r']:>9.0f} "
        f"{r:>7.3f} {100 * c:>8.1f} {k:>6.1f} {rank:>5}"
    )
print("best:", search.best_params_, f"R = {search.best_score_:.3f}")

# %%
# Accuracy against size: each point is one setting, averaged over the frames.
fig, ax = plt.subplots()
ax.scatter(100 * res["mean_compression"], res["mean_score"])
ax.axvline(20, color="grey", linestyle="--", label="budget")
ax.set_xlabel("mixture bytes, % of the filtered points'")
ax.set_ylabel("mean R")
ax.legend()
