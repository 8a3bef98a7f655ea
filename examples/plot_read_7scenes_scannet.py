"""
Reading 7-Scenes and ScanNet folders
====================================

7-Scenes (and 3DMatch, which distributes its scenes the same way) and ScanNet (as its
SensReader exporter writes it) keep one pose file per frame: a 4x4 camera-to-world
matrix, one row a line. Both store depth in millimetres; 7-Scenes writes 65535 where
the Kinect saw nothing, which :func:`~sklearn_ihgmm.io.read_rgbd_folder` turns into
the package's 0. The camera comes from the folder's own file:
``camera-intrinsics.txt`` (3x3) and ``intrinsic/intrinsic_depth.txt`` (4x4).
"""

import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.io import read_rgbd_folder
from sklearn_ihgmm.sequence import compress_frames

seq = make_depth_sequence(3, width=160, height=120, seed=1, depth_scale=1000)
root = Path(tempfile.mkdtemp())
K = np.array([[seq.fx, 0, seq.cx], [0, seq.fy, seq.cy], [0, 0, 1]])


def matrix_text(m):
    return "\n".join(" ".join(f"{v:.9f}" for v in row) for row in m) + "\n"


# %%
# 7-Scenes: ``frame-<N>.depth.png`` beside ``frame-<N>.pose.txt``. A strip of each
# image is written as 65535, "no return".
scenes = root / "chess" / "seq-01"
scenes.mkdir(parents=True)
for i, (depth, pose) in enumerate(zip(seq.depth, seq.poses)):
    stored = depth.copy()
    stored[:, :10] = 65535
    Image.fromarray(stored).save(scenes / f"frame-{i:06d}.depth.png")
    (scenes / f"frame-{i:06d}.pose.txt").write_text(matrix_text(pose))
(scenes / "camera-intrinsics.txt").write_text(matrix_text(K))

folder = read_rgbd_folder(scenes)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
holes = sum(int(np.count_nonzero(f.depth[:, :10])) for f in folder.frames)
print(f"7-Scenes: largest pose difference {error:.1e}, {holes} valid pixels in the strips")

# %%
# ScanNet: ``depth/<N>.png``, ``pose/<N>.txt`` and ``intrinsic/intrinsic_depth.txt``.
scan = root / "scene0000_00"
for name in ("depth", "pose", "intrinsic"):
    (scan / name).mkdir(parents=True)
for i, (depth, pose) in enumerate(zip(seq.depth, seq.poses)):
    Image.fromarray(depth).save(scan / "depth" / f"{i}.png")
    (scan / "pose" / f"{i}.txt").write_text(matrix_text(pose))
K4 = np.eye(4)
K4[:3, :3] = K
(scan / "intrinsic" / "intrinsic_depth.txt").write_text(matrix_text(K4))

folder = read_rgbd_folder(scan)
print(folder.summary)
error = max(np.abs(f.pose - p).max() for f, p in zip(folder.frames, seq.poses))
print(f"ScanNet: largest pose difference {error:.1e}")

# %%
# The folder's camera is the frames' own: they compress as they are.
for result in compress_frames(folder.frames, folder.camera):
    print(
        f"frame {result.index}: {result.n_points} points -> {result.model.n_components_} components"
    )
