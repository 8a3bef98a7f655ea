"""
Looking at a map in 3-D, in the browser
=======================================

:func:`sklearn_ihgmm.viewer.show` turns a map around in 3-D in the browser (a viewer on
localhost) and :func:`sklearn_ihgmm.viewer.export_html` writes the same scene as one
HTML file that opens from disk with no network: the Gaussians as splats coloured by
height, the camera path with its frustums, the last frame's depth image on its frustum
and that frame's points beside the model. Both need the viewer extra
(``pip install "sklearn-ihgmm[viewer]"``); ``ihgmm map FOLDER -o map.ihgm --html
map.html`` does the same from the command line.

The frames are those of the TUM RGB-D fr1/xyz sequence when its folder is at hand
(``$IHGMM_DATA/tum_fr1_xyz`` or ``../shared/data/tum_fr1_xyz`` beside the repository);
otherwise the package's synthetic room, so that the example runs anywhere. The page
as headless Chromium draws it (taken by the viewer's browser test):

.. image:: /_static/viewer.png
   :alt: the TUM fr1/xyz map in the viewer: splats coloured by height, camera frustums
"""

import os
import tempfile
from pathlib import Path

import numpy as np

from sklearn_ihgmm import DepthMapTransformer, GaussianMixtureMap, IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.viewer import export_html

here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
data = Path(os.environ.get("IHGMM_DATA", here.parents[1] / "shared" / "data"))
if (data / "tum_fr1_xyz").is_dir():
    import warnings

    from sklearn_ihgmm.io import read_tum_folder

    with warnings.catch_warnings():  # the shared folder holds 30 of the sequence's frames
        warnings.simplefilter("ignore", UserWarning)
        frames = read_tum_folder(data / "tum_fr1_xyz", max_frames=30)[::6]
    depths, poses = [f.depth for f in frames], np.array([f.pose for f in frames])
    camera, source = Intrinsics.preset("tum_fr1"), "TUM fr1/xyz"
else:
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(5, seed=0, fps=3.0)
    depths, poses = list(seq.depth), seq.poses
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    source = "the synthetic room"

# every frame fitted in its camera frame, moved by its pose, added to one map
gmap = GaussianMixtureMap()
for depth, pose in zip(depths, poses):
    points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)
    gmap.add(IHGaussianMixture().fit(points).apply_pose(pose))
print(f"frames {len(depths)} of {source}")
print(f"map {gmap.n_components_} components")

# %%
# The page: one file, the viewer's own script and the scene inside it. Its scene tree
# (the button at the top right) switches the layers on and off; URL parameters fix
# the camera, e.g. ``map.html?initialCameraPosition=1,0,2&initialCameraLookAt=0,0,0``.
page = export_html(
    gmap,
    Path(tempfile.mkdtemp()) / "map.html",
    poses=poses,
    depth=depths[-1],
    intrinsics=camera,
)
print(f"page {page.stat().st_size} bytes")

# %%
# Live, the same call with :func:`~sklearn_ihgmm.viewer.show` prints a URL to open;
# its panel has a checkbox per layer, the colouring (height, weight, component) and
# splats or ellipsoids::
#
#     viewer = show(gmap, poses=poses, depth=depths[-1], intrinsics=camera)
#     print(viewer.url)  # http://127.0.0.1:PORT
#     viewer.stop()
