"""
A map of a floor of rooms
=========================

:func:`~sklearn_ihgmm.datasets.make_building` builds a floor of furnished rooms along a
corridor, and :func:`~sklearn_ihgmm.datasets.building_path` walks a camera through all
of it. Every frame of one lap is fitted in its camera frame and added with its pose to
one :class:`~sklearn_ihgmm.GaussianMixtureMap`; the map is then seen from above and
rendered from one pose of the tour with ``render_depth(..., far=...)``, which draws only
what meets the view.
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, GaussianMixtureMap, IHGaussianMixture
from sklearn_ihgmm.datasets import building_path, make_building, make_depth_sequence
from sklearn_ihgmm.render import render_depth

floor = make_building(2, seed=0)
poses = building_path(floor, fps=2.0, speed=0.5)  # one lap, a frame every 25 cm
seq = make_depth_sequence(len(poses), width=160, height=120, scene=floor, poses=poses)
pre = DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
gmap = GaussianMixtureMap()
for depth, pose in zip(seq.depth, seq.poses):
    gmap.add(IHGaussianMixture().fit(pre.fit_transform(depth)), pose)
print(f"{len(poses)} frames, {gmap.n_components_} components in the map")

# %%
# From above: the walls of the floor (black), the map's components (their means,
# coloured by height) and the camera's tour (red).
fig, ax = plt.subplots(figsize=(7, 6), constrained_layout=True)
tris = floor.vertices[floor.faces]
for kind, first, stop in floor.metadata["parts"]:
    if kind == "wall":
        for t in tris[first:stop]:
            ax.plot(t[:, 0], t[:, 1], "k-", lw=1.5)
means = gmap.means_
order = np.argsort(means[:, 2])
sc = ax.scatter(means[order, 0], means[order, 1], c=means[order, 2], s=3, cmap="viridis")
ax.plot(poses[:, 0, 3], poses[:, 1, 3], "r-", lw=1)
fig.colorbar(sc, ax=ax, label="height of the component (m)")
ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="The map from above")

# %%
# One view of the tour, from the mesh (the sensor's frame) and from the map (drawn
# from the components that meet the view's frustum up to 6 m only).
i = len(poses) // 3
cam = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy, width=160, height=120)
rendered = render_depth(gmap, pose=poses[i], far=6.0, **cam)
sensor = seq.depth[i] / seq.depth_scale
both = (sensor > 0) & (rendered > 0)
print(
    f"view {i}: {100 * np.mean(rendered > 0):.1f} % of the pixels drawn, median |error| "
    f"{100 * np.median(np.abs(rendered[both] - sensor[both])):.1f} cm against the sensor"
)
fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
for ax, image, title in [
    (axes[0], sensor, "sensor frame"),
    (axes[1], rendered, "rendered from the map"),
]:
    im = ax.imshow(np.where(image > 0, image, np.nan), vmin=0.5, vmax=5.0, cmap="turbo")
    ax.set(title=title, xticks=[], yticks=[])
fig.colorbar(im, ax=axes, label="depth (m)")
plt.show()
