"""
Fusing a sequence into one map
==============================

A robot compresses every depth frame on its own, then merges the frames into one
world-frame map with :class:`~sklearn_ihgmm.GaussianMixtureMap`: each frame's mixture
is moved by the frame's camera-to-world pose, and each of its components is merged
into the nearest map component when their Hellinger distance is below
``merge_threshold``, or appended. Here the frames are those of the built-in synthetic
room, with the poses of its camera path.
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, GaussianMixtureMap, IHGaussianMixture, voxel_filter
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.metrics import reconstruction_accuracy

seq = make_depth_sequence(12, seed=0, fps=3.0)  # 3 Hz: the camera moves further per frame
camera = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy, depth_scale=seq.depth_scale)

# every frame fitted in its camera frame, as on the robot
frames = []
for depth in seq.depth:
    points = DepthMapTransformer(**camera).fit_transform(depth)
    frames.append(IHGaussianMixture().fit(points))

# the yardstick: all frames' points in the world frame, voxel filtered together
world = np.vstack([DepthMapTransformer(**camera, voxel_size=None, pose=pose).fit_transform(d)
                   for d, pose in zip(seq.depth, seq.poses)])
world = voxel_filter(world, 0.1)
print(f"{len(seq.depth)} frames, {len(world)} world points after a 0.1 m voxel filter")

# %%
# Add the frames one by one, at three merge thresholds; threshold 0 merges nothing
# (only identical Gaussians), so that map holds all frames' components side by side.
thresholds = (0.0, 0.5, 0.9, 0.99)
growth = {}
maps = {}
for threshold in thresholds:
    gmap = GaussianMixtureMap(threshold)
    growth[threshold] = []
    for model, pose in zip(frames, seq.poses):
        gmap.add(model, pose)
        growth[threshold].append(gmap.n_components_)
    maps[threshold] = gmap

refit = IHGaussianMixture().fit(world)
print(f"{'model':<36} {'components':>10} {'bytes':>7} {'R':>6}")
for threshold, gmap in maps.items():
    name = f"GaussianMixtureMap({threshold})" + (" side by side" if threshold == 0 else "")
    r = reconstruction_accuracy(world, gmap.model_)
    print(f"{name:<36} {gmap.n_components_:>10} {gmap.nbytes_:>7} {r:>6.3f}")
print(f"{'one IHGaussianMixture on all points':<36} {refit.n_components_:>10} "
      f"{len(refit.to_bytes()):>7} {reconstruction_accuracy(world, refit):>6.3f}")

# %%
# Merging at the default 0.9 shrinks the map several times over, R about unchanged, but
# stays below a refit on all the points: components offset by pose and sensor noise merge
# into thicker Gaussians whose 3-sigma ellipsoids reach into empty cells. Fusing costs a
# few milliseconds a frame; the refit needs every frame's points in one place.
#
# The map grows with the surface the camera has seen, not with the number of frames.
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4), constrained_layout=True)
n = np.arange(1, len(frames) + 1)
for threshold, counts in growth.items():
    style = dict(color="k", linestyle="--") if threshold == 0 else dict(marker="o")
    label = "side by side (0)" if threshold == 0 else f"Hellinger {threshold}"
    ax0.plot(n, counts, label=label, **style)
ax0.set_xlabel("frames added")
ax0.set_ylabel("map components")
ax0.legend()

# the default map seen from above (world z up), with the camera path
gmap = maps[0.9]
ax1.scatter(world[:, 0], world[:, 1], s=2, c="0.8", label="world points")
ax1.scatter(gmap.means_[:, 0], gmap.means_[:, 1], s=4000 * gmap.weights_, alpha=0.6,
            label="map components (area ~ weight)")
ax1.plot(seq.poses[:, 0, 3], seq.poses[:, 1, 3], "r.-", label="camera")
ax1.set_aspect("equal")
ax1.set_xlabel("x (m)")
ax1.set_ylabel("y (m)")
ax1.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
ax1.set_title(f"GaussianMixtureMap(0.9): {gmap.n_components_} components")
