"""
Cross-validating the lambda weights with GridSearchCV
=====================================================

Within one point cloud, :class:`~sklearn.model_selection.GridSearchCV` can choose the
weights of the evaluation index by cross-validation: each setting is fitted to part
of the points and scored on the held-out rest. The score here is the reconstruction
accuracy R of the held-out points
(:func:`~sklearn_ihgmm.model_selection.reconstruction_scorer`), next to their mean
log-likelihood (the estimator's own ``score``).

The estimator is a :class:`~sklearn.pipeline.Pipeline`: a first step moves the
camera-frame points into the world frame with the frame's pose, so the mixture is a
world-frame map; the grid names the mixture's parameters with the step's prefix.
"""

import matplotlib.pyplot as plt
import numpy as np
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.model_selection import reconstruction_scorer

seq = make_depth_sequence(1, seed=3)
points = DepthMapTransformer(
    seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale
).fit_transform(seq.depth[0])
print(f"{len(points)} voxel-filtered camera-frame points")


def camera_to_world(X, pose):
    """Apply a 4x4 camera-to-world pose to points (n, 3)."""
    return X @ pose[:3, :3].T + pose[:3, 3]


pipe = make_pipeline(
    FunctionTransformer(camera_to_world, kw_args={"pose": seq.poses[0]}),
    IHGaussianMixture(),
)
grid = {
    "ihgaussianmixture__lambda_c": [50.0, 150.0, 500.0],
    "ihgaussianmixture__lambda_r": [50.0, 100.0, 200.0],
}

# %%
# The filtered points come sorted by voxel index, that is by position: shuffle the
# folds, or each fold would hold out one slab of the room.
search = GridSearchCV(
    pipe,
    grid,
    scoring={"R": reconstruction_scorer, "log-likelihood": lambda est, X, y=None: est.score(X)},
    refit="R",
    cv=KFold(3, shuffle=True, random_state=0),
    return_train_score=True,
).fit(points)

res = search.cv_results_
print(
    f"{'lambda_c':>9} {'lambda_r':>9} {'train R':>8} {'held-out R':>11} {'log-lik':>8} {'rank':>5}"
)
for p, tr, r, ll, rank in zip(
    res["params"],
    res["mean_train_R"],
    res["mean_test_R"],
    res["mean_test_log-likelihood"],
    res["rank_test_R"],
):
    print(
        f"{p['ihgaussianmixture__lambda_c']:>9.0f} {p['ihgaussianmixture__lambda_r']:>9.0f} "
        f"{tr:>8.3f} {r:>11.3f} {ll:>8.2f} {rank:>5}"
    )
best = search.best_estimator_[-1]
print("best:", search.best_params_, f"-> {best.n_components_} components on all points")

# %%
# Held-out R for each pair of weights. A held-out fold holds a third of the points, so
# the cells it leaves empty count against every ellipsoid that reaches them: held-out R
# is lower than training R throughout. On one frame, cross-validation clearly separates
# the settings that under-fit (a large ``lambda_c`` with a small ``lambda_r``) from the
# rest, but hardly ranks the rest. To choose one setting for a whole sequence, score
# every frame instead (:class:`~sklearn_ihgmm.model_selection.FrameGridSearch`, see
# :ref:`sphx_glr_auto_examples_plot_frame_grid_search.py`).
lc = grid["ihgaussianmixture__lambda_c"]
lr = grid["ihgaussianmixture__lambda_r"]
table = np.array(res["mean_test_R"]).reshape(len(lc), len(lr))
fig, ax = plt.subplots(figsize=(4.5, 3.6))
im = ax.imshow(table, cmap="viridis")
ax.set_xticks(range(len(lr)), [f"{v:g}" for v in lr])
ax.set_yticks(range(len(lc)), [f"{v:g}" for v in lc])
ax.set_xlabel("lambda_r")
ax.set_ylabel("lambda_c")
for (i, j), v in np.ndenumerate(table):
    ax.text(j, i, f"{v:.3f}", ha="center", va="center", color="w")
fig.colorbar(im, ax=ax, label="held-out R")
ax.set_title("3-fold cross-validation")
fig.tight_layout()
