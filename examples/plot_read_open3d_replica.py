"""
Reading Open3D / Redwood and Replica folders
============================================

Open3D's reconstruction system and the Redwood data sets keep the whole trajectory in
one ``.log`` file (per frame a line of three numbers, then a 4x4 camera-to-world
matrix) and the camera in a ``PinholeCameraIntrinsic`` JSON (its matrix column-major);
depth is in millimetres. Replica, as NICE-SLAM renders it, writes
``results/depth<N>.png`` in units of 1/6553.5 m (the 16 bits span 10 m) and
``traj.txt``, a row-major 4x4 pose of 16 numbers a line.
:func:`~sklearn_ihgmm.io.read_rgbd_folder` reads both, with their cameras.
"""

import json
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.io import read_rgbd_folder

root = Path(tempfile.mkdtemp())
seq = make_depth_sequence(3, width=160, height=120, seed=2, depth_scale=1000)

# %%
# Open3D / Redwood: ``depth/*.png``, ``trajectory.log`` and ``camera_*.json``.
o3d = root / "livingroom1"
(o3d / "depth").mkdir(parents=True)
log = []
for i, (depth, pose) in enumerate(zip(seq.depth, seq.poses)):
    Image.fromarray(depth).save(o3d / "depth" / f"{i:05d}.png")
    log.append(f"{i} {i} {i + 1}\n" + "\n".join(" ".join(f"{v:.9f}" for v in r) for r in pose))
(o3d / "trajectory.log").write_text("\n".join(log) + "\n")
intrinsic = [seq.fx, 0, 0, 0, seq.fy, 0, seq.cx, seq.cy, 1]  # column-major
(o3d / "camera_primesense.json").write_text(
    json.dumps({"width": 160, "height": 120, "intrinsic_matrix": intrinsic})
)

folder = read_rgbd_folder(o3d)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
print(f"Open3D: largest pose difference {error:.1e}, camera {folder.camera}")

# %%
# Replica: ``results/depth<N>.png``, ``traj.txt`` and, beside the scenes,
# NICE-SLAM's ``cam_params.json`` (without it the reader takes NICE-SLAM's published
# 1200x680 camera).
seq = make_depth_sequence(3, width=160, height=120, seed=2, depth_scale=6553.5)
replica = root / "Replica" / "room0"
(replica / "results").mkdir(parents=True)
for i, depth in enumerate(seq.depth):
    Image.fromarray(depth).save(replica / "results" / f"depth{i:06d}.png")
(replica / "traj.txt").write_text(
    "\n".join(" ".join(f"{v:.9f}" for v in pose.ravel()) for pose in seq.poses) + "\n"
)
camera = {"w": 160, "h": 120, "fx": seq.fx, "fy": seq.fy, "cx": seq.cx, "cy": seq.cy}
(root / "Replica" / "cam_params.json").write_text(
    json.dumps({"camera": camera | {"scale": 6553.5}})
)

folder = read_rgbd_folder(replica)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
metres = max(float(f.depth.max()) for f in folder.frames) / folder.camera.depth_scale
print(f"Replica: largest pose difference {error:.1e}, farthest pixel {metres:.2f} m")
