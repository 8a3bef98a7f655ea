"""
Reading TUM RGB-D and ICL-NUIM folders
======================================

TUM RGB-D and ICL-NUIM write their poses as translations and unit quaternions
(``tx ty tz qx qy qz qw``): TUM in ``groundtruth.txt``, one row per motion-capture
time stamp, ICL-NUIM in ``pose.txt``, one row per frame. Both store depth in fifths of
a millimetre (5000 units per metre). :func:`~sklearn_ihgmm.io.read_rgbd_folder`
recognises each layout from its files and reads frames, poses and, where the data set
publishes it, the camera. Here each folder is written from the built-in synthetic room,
then read back; the poses come back as they were written.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from PIL import Image
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import GaussianMixtureMap, Intrinsics
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.io import read_rgbd_folder
from sklearn_ihgmm.plotting import plot_map_from_above
from sklearn_ihgmm.sequence import compress_frames

seq = make_depth_sequence(4, width=160, height=120, seed=0, fps=3.0, depth_scale=5000)
root = Path(tempfile.mkdtemp())


def quaternion_row(pose):
    q = Rotation.from_matrix(pose[:3, :3]).as_quat()  # qx qy qz qw, as TUM orders them
    return " ".join(f"{v:.9f}" for v in (*pose[:3, 3], *q))


# %%
# TUM RGB-D: ``depth/<timestamp>.png`` and ``groundtruth.txt``; each frame takes the
# row nearest its time stamp. The folder does not say which camera took it (TUM's
# sequences do, by their names: ``rgbd_dataset_freiburg1_xyz`` is read with the
# ``tum_fr1`` preset), so the camera is given.
tum = root / "demo_sequence"
(tum / "depth").mkdir(parents=True)
rows = []
for t, depth, pose in zip(seq.timestamps, seq.depth, seq.poses):
    Image.fromarray(depth).save(tum / "depth" / f"{100 + t:.6f}.png")
    rows.append(f"{100 + t:.6f} {quaternion_row(pose)}")
(tum / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(rows))

folder = read_rgbd_folder(tum)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
print(f"TUM RGB-D: largest pose difference {error:.1e}, depth scale {folder.depth_scale:g}")

# %%
# ICL-NUIM: ``depth/1.png, 2.png, ...`` and ``pose.txt``. ICL-NUIM's camera has a
# negative focal length, ``fy = -480``; the package takes ``fy = +480``, which mirrors
# each frame's points in y, and reads the poses mirrored to match (``M T M``,
# ``M = diag(1, -1, 1, 1)``). So a folder written in ICL-NUIM's convention
# (mirrored here) reads back as the poses of the package's convention.
icl = root / "living_room"
(icl / "depth").mkdir(parents=True)
mirror = np.diag([1.0, -1.0, 1.0, 1.0])
for i, depth in enumerate(seq.depth, start=1):
    Image.fromarray(depth).save(icl / "depth" / f"{i}.png")
(icl / "pose.txt").write_text("\n".join(quaternion_row(mirror @ p @ mirror) for p in seq.poses))

folder = read_rgbd_folder(icl)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
print(f"ICL-NUIM: largest pose difference {error:.1e}, depth scale {folder.depth_scale:g}")

# %%
# The published camera is ICL-NUIM's 640x480 one; these frames are 160x120 renders,
# so their own camera replaces it (on the command line: ``--fx --fy --cx --cy``). Each
# frame is compressed in its camera frame, moved by its pose and added to one map.
camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=folder.depth_scale)
gmap = GaussianMixtureMap()
for frame, result in zip(folder.frames, compress_frames(folder.frames, camera)):
    gmap.partial_fit(result.model.apply_pose(frame.pose))
print(f"{len(folder.frames)} frames -> a map of {gmap.n_components_} components")

fig, ax = plt.subplots(figsize=(5, 5))
plot_map_from_above(gmap, np.array([f.pose for f in folder.frames]), ax=ax)
ax.set_title("ICL-NUIM layout, read back and mapped")
