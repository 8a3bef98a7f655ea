"""
Fusing a sequence into one map
==============================

A robot compresses every depth frame on its own, in its camera frame, moves the mixture
by the frame's camera-to-world pose and adds it to one world-frame
:class:`~sklearn_ihgmm.GaussianMixtureMap` (what ``ihgmm map FOLDER -o map.ihgm`` does
for a TUM-style folder). The map sees only the frames' models, never their points. Here
the frames are those of the built-in synthetic room, with the poses of its camera path;
the yardstick is one :class:`~sklearn_ihgmm.IHGaussianMixture` refitted on all frames'
points in the world frame.
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, GaussianMixtureMap, IHGaussianMixture, voxel_filter
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.metrics import reconstruction_accuracy
from sklearn_ihgmm.plotting import plot_map_from_above

seq = make_depth_sequence(12, seed=0, fps=3.0)  # 3 Hz: the camera moves further per frame
camera = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy, depth_scale=seq.depth_scale)

# every frame fitted in its camera frame, as on the robot, then posed
frames = [
    IHGaussianMixture().fit(DepthMapTransformer(**camera).fit_transform(depth)).apply_pose(pose)
    for depth, pose in zip(seq.depth, seq.poses)
]

# the yardstick: all frames' points in the world frame, voxel filtered together
world = np.vstack(
    [
        DepthMapTransformer(**camera, voxel_size=None, pose=pose).fit_transform(d)
        for d, pose in zip(seq.depth, seq.poses)
    ]
)
world = voxel_filter(world, 0.1)
print(f"{len(frames)} frames, {len(world)} world points after a 0.1 m voxel filter")

# %%
# Two merge rules: the default keeps a merge only when the fit's own criterion (E)
# prefers the merged Gaussian to the pair; ``"nearest"`` is GMMap's rule (the nearest
# map component within Hellinger 0.9).
maps, growth = {}, {}
for merge in ("criterion", "nearest"):
    gmap = GaussianMixtureMap(merge=merge)
    growth[merge] = [gmap.partial_fit(model).n_components_ for model in frames]
    maps[merge] = gmap

refit = IHGaussianMixture().fit(world)
print(f"{'model':<36} {'components':>10} {'bytes':>7} {'R':>6} {'log-lik':>8}")
for merge, gmap in maps.items():
    print(
        f"{'GaussianMixtureMap(merge=' + repr(merge) + ')':<36} {gmap.n_components_:>10} "
        f"{gmap.nbytes_:>7} {reconstruction_accuracy(world, gmap.model_):>6.3f} "
        f"{gmap.model_.score(world):>8.2f}"
    )
print(
    f"{'one IHGaussianMixture on all points':<36} {refit.n_components_:>10} "
    f"{len(refit.to_bytes()):>7} {reconstruction_accuracy(world, refit):>6.3f} "
    f"{refit.score(world):>8.2f}"
)

# %%
# The criterion's map has a higher R than GMMap's rule with fewer components, about as
# many as the refit; neither reaches the refit's R and log-likelihood (the user guide's
# fusion section has the measured tables on real frames). The map grows with the
# surface the camera has seen, not with the number of frames.
fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
n = np.arange(1, len(frames) + 1)
ax.plot(n, np.cumsum([m.n_components_ for m in frames]), "k--", label="all frames' components")
for merge, counts in growth.items():
    ax.plot(n, counts, marker="o", label=f"merge={merge!r}")
ax.set_xlabel("frames added")
ax.set_ylabel("map components")
ax.legend()

# %%
# The map seen from above (world z up) with the camera path, as ``ihgmm map`` draws it.
fig = plot_map_from_above(maps["criterion"], seq.poses, points=world)
