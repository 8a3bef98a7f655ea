"""``ihgmm track``: camera poses of a folder without poses (odometry)."""

import sys
import time

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    positive_int,
    read_input,
    write_atomic,
)
from ._compile import compile_if_cold


def add_parser(sub):
    trk = sub.add_parser(
        "track",
        help="camera poses of a folder without poses (odometry)",
        description="Compress every frame of an RGB-D folder and register each to the map "
        "of the frames before it (or to the previous frame); write the camera-"
        "to-world trajectory in the TUM format.",
    )
    trk.add_argument("input", help="an RGB-D folder")
    trk.add_argument("-o", "--output", required=True, help="output trajectory (.txt)")
    trk.add_argument(
        "--frames", type=positive_int, default=None, help="use only the first N frames"
    )
    trk.add_argument(
        "--to",
        choices=["map", "previous"],
        default="map",
        help="register each frame to the map so far (default) or the previous frame",
    )
    add_camera_arguments(trk)
    trk.set_defaults(run=run_track)


def frame_models(frames, camera, criterion="E"):
    """One fitted mixture per depth frame (camera coordinates)."""
    from .._estimator import IHGaussianMixture
    from ..sequence import FrameError, compress_frames

    try:
        return [
            r.model for r in compress_frames(frames, camera, estimator=IHGaussianMixture(criterion))
        ]
    except FrameError as exc:
        raise CommandError(f"{exc.path or exc}: {exc.reason}") from exc


def tum_trajectory(frames, poses):
    """Lines ``timestamp tx ty tz qx qy qz qw`` (TUM RGB-D trajectory format)."""
    from scipy.spatial.transform import Rotation

    lines = ["# timestamp tx ty tz qx qy qz qw (camera-to-world, ihgmm track)"]
    for frame, pose in zip(frames, poses):
        q = Rotation.from_matrix(pose[:3, :3]).as_quat()
        lines.append(f"{frame.timestamp:.6f} " + " ".join(f"{v:.9f}" for v in (*pose[:3, 3], *q)))
    return "\n".join(lines) + "\n"


def track_poses(frames, camera, to="map", report=None):
    """Camera-to-world poses of depth frames by registration (the first is the identity).

    Registrations that did not converge are listed on stderr (they keep their best pose).
    """
    import warnings

    from ..maps import GaussianMixtureMap
    from ..registration import RegistrationWarning, track

    models = frame_models(frames, camera)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RegistrationWarning)
        poses, results = track(
            models, map=GaussianMixtureMap() if to == "map" else None, return_results=True
        )
    lost = [i + 1 for i, r in enumerate(results) if not r.converged]
    if lost:
        why = f": {caught[0].message}" if caught else " (max_iter reached)"
        print(
            f"ihgmm: warning: {len(lost)} registration(s) did not converge (frames "
            f"{', '.join(map(str, lost[:10]))}{' ...' if len(lost) > 10 else ''}){why}",
            file=sys.stderr,
        )
    return poses


def run_track(args):
    frames, camera, read = read_input(args, max_frames=args.frames)
    compile_if_cold(args)
    start = time.perf_counter()
    poses = track_poses(frames, camera, args.to)
    seconds = time.perf_counter() - start
    write_atomic(args.output, tum_trajectory(frames, poses).encode())
    print(f"{len(frames)} frames tracked ({args.to}) in {seconds:.2f} s -> {args.output}")
    if read:
        print(read)
    if all(f.pose is not None for f in frames):
        truth = np.linalg.inv(frames[0].pose) @ np.stack([f.pose for f in frames])
        ate = np.sqrt(np.mean(np.sum((poses[:, :3, 3] - truth[:, :3, 3]) ** 2, axis=1)))
        print(
            f"against the folder's ground truth: ATE {100 * ate:.2f} cm (RMSE, first pose aligned)"
        )
    return EXIT_OK
