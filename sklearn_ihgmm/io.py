"""Reading depth data: 16-bit depth PNGs, RGB-D data sets' folders and ROS bags.

- :func:`read_depth_png`: one 16-bit depth image, values as stored;
- :func:`read_rgbd_folder`: a data set's folder as it is distributed (TUM RGB-D,
  7-Scenes / 3DMatch, Open3D / Redwood, ICL-NUIM, ScanNet, Replica), recognised from its
  files, with its poses and camera (see :doc:`/datasets`); :func:`read_tum_folder` reads
  the TUM layout alone;
- :func:`read_rosbag` and :func:`rosbag_topics`: ROS 1 and ROS 2 bags (extra ``ros``).

The readers live in private modules, one per kind of input; this module names them.
"""

from ._depth_png import MAX_PIXELS, read_depth_png
from ._frames import DepthFrame, quaternion_to_matrix
from ._rgbd_folders import LAYOUTS, RGBDFolder, read_rgbd_folder
from ._rosbag import read_rosbag, rosbag_topics
from ._tum import read_tum_folder

#: Largest depth image the readers decode by default (``max_pixels``): 8K, 7680 x 4320,
#: the largest size docs/limits.rst measures (0.13 s, 66 MB as uint16). A bigger
#: header is refused before any pixel is decoded (a small PNG can declare a huge image).
MAX_PIXELS = MAX_PIXELS

#: The folder layouts :func:`read_rgbd_folder` recognises, by key (``"tum"``,
#: ``"7scenes"``, ``"open3d"``, ``"icl_nuim"``, ``"scannet"``, ``"replica"``): each one's
#: name, the files it needs, depth scale (stored units per metre), "no return" value
#: besides 0, depth camera (for the range checks) and the source of these conventions.
LAYOUTS = LAYOUTS

__all__ = [
    "DepthFrame",
    "LAYOUTS",
    "MAX_PIXELS",
    "RGBDFolder",
    "read_depth_png",
    "read_rgbd_folder",
    "read_tum_folder",
    "read_rosbag",
    "rosbag_topics",
    "quaternion_to_matrix",
]
