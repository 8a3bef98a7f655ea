"""
Exporting the ellipsoids as a mesh
==================================

:func:`~sklearn_ihgmm.to_trimesh` turns every component into its 3-sigma ellipsoid, all
in one :class:`trimesh.Trimesh` with a colour per ellipsoid (by weight, or one hue per
component), ready for a viewer or a file: PLY, GLB, OBJ, STL and the other formats
trimesh writes.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import trimesh
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, to_trimesh
from sklearn_ihgmm.datasets import make_depth_sequence

seq = make_depth_sequence(1, seed=0)
pre = DepthMapTransformer(
    seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale, pose=seq.poses[0]
)  # world frame, z up
points = pre.fit_transform(seq.depth[0])
gmm = IHGaussianMixture().fit(points)

mesh = to_trimesh(gmm, n_sigma=3.0, color_by="component", subdivisions=2)
print(f"{gmm.n_components_} ellipsoids: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces")

# %%
# Write it to a temporary folder, read it back.
with tempfile.TemporaryDirectory() as folder:
    for name in ("ellipsoids.ply", "ellipsoids.glb"):
        path = Path(folder) / name
        mesh.export(path)
        back = trimesh.load(path, force="mesh")
        print(f"{name:<15} {path.stat().st_size:>8} bytes, {len(back.faces)} faces read back")
print(f"the mixture itself: {len(gmm.to_bytes())} bytes")

# %%
# The same mesh drawn with matplotlib (a viewer such as the trimesh one, MeshLab or
# Blender shows it interactively), over the points it models.
mesh = to_trimesh(gmm, n_sigma=2.0, color_by="component", subdivisions=1)
fig = plt.figure(figsize=(7, 6))
ax = fig.add_subplot(projection="3d")
ax.add_collection3d(
    Poly3DCollection(
        mesh.triangles, facecolors=mesh.visual.face_colors / 255, linewidths=0, alpha=0.6
    )
)
ax.scatter(*points.T, s=1, c="k")
lo, hi = points.min(axis=0), points.max(axis=0)
centre, half = (lo + hi) / 2, (hi - lo).max() / 2
ax.set(
    xlim=(centre[0] - half, centre[0] + half),
    ylim=(centre[1] - half, centre[1] + half),
    zlim=(centre[2] - half, centre[2] + half),
    xlabel="x (m)",
    ylabel="y (m)",
    zlabel="z (m)",
)
ax.view_init(elev=25, azim=-120)
ax.set_title(f"{gmm.n_components_} components, 2-sigma ellipsoids")
print(f"extent of the points: {np.round(hi - lo, 2)} m")
