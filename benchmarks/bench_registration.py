"""Registration on the shared TUM fr1/xyz frames: ``register`` against ICP baselines.

Re-measures the table of issue 13 in one process, one thread::

    python benchmarks/bench_registration.py [--repeats 3] [--trials 100]
        [--json benchmarks/results/registration.json]

Pairs: the 29 consecutive and 25 five-apart pairs of the 30 frames; frame ``i`` is the
source, frame ``i + gap`` the target, the truth ``inv(P_target) P_source`` from the
ground-truth poses (nearest time stamp, as ``read_tum_folder`` pairs them). Errors of
the estimated relative pose: translation (cm) and rotation angle (deg), median and 90th
percentile over the pairs, and the worst pair. The ground truth is recorded at 100 Hz
and the depth images at 30 Hz, so the nearest row is up to 5 ms off a depth image's
time stamp (0.1-0.2 cm of camera motion on fr1/xyz); as a second, documented reference
the same errors are also given against the ground truth interpolated to the depth time
stamps (linear in translation, SLERP in rotation; ``*_interp`` in the JSON). The
nearest-row reference is the issue's, and the headline.

Methods, all from the identity:

- ``register`` (``method="l2"`` with ``robust=True``, the default, also with
  ``robust=False``, and ``"likelihood"``) on the two frames' ``IHGaussianMixture()``
  models of their 0.1 m voxel-filtered points; the fits are not timed.
- Open3D point-to-plane ICP and generalized ICP, and small_gicp GICP, on the raw points
  of the depth images (every valid pixel, ``depth_to_points``) voxel-downsampled at 0.02 m
  and 0.1 m, normals / covariances from 20 neighbours; maximum correspondence distance
  five voxels (0.1 m, 0.5 m); their default iteration limits and convergence criteria
  (Open3D 30 iterations, small_gicp 20). Downsampling and normals are done once per frame
  and not timed, like the fits.

Times are the best of ``--repeats`` interleaved runs per pair (every method runs on a
pair before the next pair, in an order that rotates; each timed call directly follows an
untimed call of the same method on the same pair, so that no method is timed with cold
caches after another's), median over the pairs; ``ratio`` is the baseline's time over
``register``'s on the same pairs. Odometry: ``track`` frame to previous and
frame to map (a ``GaussianMixtureMap``), absolute trajectory error (RMSE of the
positions, first pose aligned). Two maps: frames 0-14 and 15-29 fused separately
(ground-truth poses, ``GaussianMixtureMap``), the first moved by a random rigid motion
(yaw uniform in +-180 deg, roll and pitch in +-20 deg, a translation of uniform length
up to 1 m in a uniform direction), then ``register(..., global_search=True)``; also on
the built-in synthetic room (``make_depth_sequence(30)``, Kinect noise).
"""

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import _common  # noqa: F401  (one thread; first)
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm._tum import _read_groundtruth, read_tum_folder
from sklearn_ihgmm.depth import depth_to_points
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.registration import RegistrationWarning, register, track

GAPS = (1, 5)
VOXELS = (0.02, 0.1)


def errors(estimate, truth):
    E = np.linalg.inv(truth) @ estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1)))
    return 100 * float(np.linalg.norm(E[:3, 3])), float(angle)


def interpolated_poses(folder, timestamps):
    """Camera-to-world poses of ``groundtruth.txt`` (as ``read_tum_folder`` reads it)
    interpolated to ``timestamps``: linear in translation, SLERP in rotation, between
    the two rows around each stamp (the nearest row at either end)."""
    times, rows = _read_groundtruth(Path(folder) / "groundtruth.txt")
    poses = []
    for stamp in timestamps:
        k = int(np.clip(np.searchsorted(times, stamp), 1, len(times) - 1))
        s = float(np.clip((stamp - times[k - 1]) / (times[k] - times[k - 1]), 0.0, 1.0))
        pose = np.eye(4)
        pose[:3, 3] = (1 - s) * rows[k - 1, :3, 3] + s * rows[k, :3, 3]
        pose[:3, :3] = Slerp([0.0, 1.0], Rotation.from_matrix(rows[k - 1 : k + 1, :3, :3]))(
            s
        ).as_matrix()
        poses.append(pose)
    return poses


def baselines():
    """name -> (prepare(points, voxel) -> cloud, align(source, target, voxel) -> pose)."""
    import open3d as o3d
    import small_gicp

    def o3d_cloud(points, voxel):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        cloud = cloud.voxel_down_sample(voxel)
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
        cloud.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(20))
        return cloud

    reg = o3d.pipelines.registration

    def o3d_plane(src, tgt, voxel):
        return reg.registration_icp(
            src, tgt, 5 * voxel, np.eye(4), reg.TransformationEstimationPointToPlane()
        ).transformation

    def o3d_gicp(src, tgt, voxel):
        return reg.registration_generalized_icp(
            src, tgt, 5 * voxel, np.eye(4), reg.TransformationEstimationForGeneralizedICP()
        ).transformation

    def sg_cloud(points, voxel):
        return small_gicp.preprocess_points(
            points, downsampling_resolution=voxel, num_neighbors=20, num_threads=1
        )

    def sg_gicp(src, tgt, voxel):
        return small_gicp.align(
            tgt[0],
            src[0],
            tgt[1],
            np.eye(4),
            registration_type="GICP",
            max_correspondence_distance=5 * voxel,
            num_threads=1,
        ).T_target_source

    return {
        "Open3D ICP point-to-plane": (o3d_cloud, o3d_plane),
        "Open3D GICP": (o3d_cloud, o3d_gicp),
        "small_gicp GICP": (sg_cloud, sg_gicp),
    }


def summarise(errs, times, errs_interp=None):
    e = np.asarray(errs)
    out = {
        "t_median_cm": float(np.median(e[:, 0])),
        "t_p90_cm": float(np.percentile(e[:, 0], 90)),
        "t_max_cm": float(e[:, 0].max()),
        "r_median_deg": float(np.median(e[:, 1])),
        "r_p90_deg": float(np.percentile(e[:, 1], 90)),
        "r_max_deg": float(e[:, 1].max()),
        "ms_median": float(np.median(times)) if times is not None else None,
        "ms_max": float(np.max(times)) if times is not None else None,
    }
    if errs_interp is not None:
        ei = np.asarray(errs_interp)
        out.update(
            t_median_cm_interp=float(np.median(ei[:, 0])),
            t_p90_cm_interp=float(np.percentile(ei[:, 0], 90)),
            t_max_cm_interp=float(ei[:, 0].max()),
            r_median_deg_interp=float(np.median(ei[:, 1])),
        )
    return out


def pairs_table(frames, models, repeats, quick=False, interp=None):
    methods = {  # name -> (voxel, fn(i, j) -> pose); the first is the default
        "register (l2, robust: default)": (0.1, lambda i, j: register(models[i], models[j]).pose),
        "register (l2, robust=False)": (
            0.1,
            lambda i, j: register(models[i], models[j], robust=False).pose,
        ),
        "register (likelihood)": (
            0.1,
            lambda i, j: register(models[i], models[j], method="likelihood").pose,
        ),
    }
    raw = [depth_to_points(f.depth, 517.3, 516.5, 318.6, 255.3, 5000.0) for f in frames]
    for name, (prepare, align) in baselines().items():
        if quick and name != "small_gicp GICP":
            continue
        for voxel in (0.1,) if quick else VOXELS:
            clouds = [prepare(p, voxel) for p in raw]
            methods[f"{name}|{voxel}"] = (
                voxel,
                lambda i, j, c=clouds, a=align, v=voxel: a(c[i], c[j], v),
            )
    rows = []
    for gap in GAPS:
        pairs = [(i, i + gap) for i in range(len(frames) - gap)]
        truth = [np.linalg.inv(frames[j].pose) @ frames[i].pose for i, j in pairs]
        truth_i = [np.linalg.inv(interp[j]) @ interp[i] for i, j in pairs] if interp else None

        def both(estimates, times):
            near = [errors(E, T) for E, T in zip(estimates, truth)]
            return summarise(
                near, times, [errors(E, T) for E, T in zip(estimates, truth_i)] if interp else None
            )

        rows.append(
            dict(
                method="(ground-truth motion itself)",
                voxel=None,
                gap=gap,
                **both([np.eye(4)] * len(pairs), None),
            )
        )
        best = {name: np.full(len(pairs), np.inf) for name in methods}
        poses = {}
        names = list(methods)
        for rep in range(repeats):
            for k, (i, j) in enumerate(pairs):
                shift = (rep + k) % len(names)  # no method always runs first
                for name in names[shift:] + names[:shift]:
                    fn = methods[name][1]
                    fn(i, j)  # warm: the caches hold this method's code and data
                    start = time.perf_counter()
                    poses[name, k] = fn(i, j)
                    best[name][k] = min(best[name][k], time.perf_counter() - start)
        ours = np.median(1e3 * best[names[0]])
        for name, (voxel, _) in methods.items():
            ms = 1e3 * best[name]
            row = dict(
                method=name.split("|")[0],
                voxel=voxel,
                gap=gap,
                **both([poses[name, k] for k in range(len(pairs))], ms),
            )
            row["time_ratio_to_register"] = float(np.median(ms) / ours)
            rows.append(row)
            print(
                f"gap {gap} {name:36s} t {row['t_median_cm']:.2f}/{row['t_p90_cm']:.2f} "
                f"(max {row['t_max_cm']:.2f}) cm  r {row['r_median_deg']:.2f}/"
                f"{row['r_p90_deg']:.2f} (max {row['r_max_deg']:.2f}) deg  "
                f"{row['ms_median']:.3f} ms  x{row['time_ratio_to_register']:.2f}"
                + (
                    f"  [interp t {row['t_median_cm_interp']:.2f}/{row['t_p90_cm_interp']:.2f}"
                    f" (max {row['t_max_cm_interp']:.2f}) r {row['r_median_deg_interp']:.2f}]"
                    if interp
                    else ""
                ),
                file=sys.stderr,
            )
    return rows


def odometry(frames, models, interp=None):
    truth = np.linalg.inv(frames[0].pose) @ np.stack([f.pose for f in frames])
    truth_i = np.linalg.inv(interp[0]) @ np.stack(interp) if interp else None
    out = {}
    for name, gmap, options in (
        ("frame to previous (default)", None, {}),
        ("frame to map", GaussianMixtureMap(), {}),
        ("frame to previous, robust=False", None, dict(robust=False)),
        ("frame to map, robust=False", GaussianMixtureMap(), dict(robust=False)),
    ):
        start = time.perf_counter()
        poses, results = track(models, map=gmap, return_results=True, **options)
        seconds = time.perf_counter() - start
        ate = np.sqrt(np.mean(np.sum((poses[:, :3, 3] - truth[:, :3, 3]) ** 2, axis=1)))
        out[name] = dict(
            ate_cm=100 * float(ate),
            seconds=seconds,
            unconverged=int(sum(not r.converged for r in results)),
        )
        extra = ""
        if interp:
            d = poses[:, :3, 3] - truth_i[:, :3, 3]
            out[name]["ate_cm_interp"] = 100 * float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
            extra = f" (interpolated truth {out[name]['ate_cm_interp']:.2f} cm)"
        print(f"odometry {name}: ATE {100 * ate:.2f} cm{extra}, {seconds:.2f} s", file=sys.stderr)
    return out


def random_motion(rng):
    M = np.eye(4)
    M[:3, :3] = Rotation.from_euler(
        "zyx", [rng.uniform(-180, 180), rng.uniform(-20, 20), rng.uniform(-20, 20)], degrees=True
    ).as_matrix()
    d = rng.normal(size=3)
    M[:3, 3] = d / np.linalg.norm(d) * rng.uniform(0, 1)
    return M


def two_maps(first, second, truth_second_to_first, trials, seed):
    """``first`` moved by random motions, registered onto ``second`` without a guess."""
    rng = np.random.default_rng(seed)
    ok, times, errs = 0, [], []
    for _ in range(trials):
        M = random_motion(rng)
        start = time.perf_counter()
        result = register(first.model_.apply_pose(M), second, global_search=True)
        times.append(time.perf_counter() - start)
        # the truth carries moved-first coordinates to second's: truth_second_to_first^-1 M^-1
        truth = np.linalg.inv(truth_second_to_first) @ np.linalg.inv(M)
        t, r = errors(result.pose, truth)
        errs.append((t, r))
        ok += t <= 5 and r <= 2
    errs = np.array(errs)
    return dict(
        trials=trials,
        recovered=int(ok),
        seconds_median=float(np.median(times)),
        seconds_max=float(np.max(times)),
        t_median_cm=float(np.median(errs[:, 0])),
        r_median_deg=float(np.median(errs[:, 1])),
        n_components=[first.n_components_, second.n_components_],
    )


def maps_of(depths, poses, intrinsics):
    maps = []
    for part in (slice(0, 15), slice(15, 30)):
        gmap = GaussianMixtureMap(intrinsics=intrinsics)
        for depth, pose in zip(depths[part], poses[part]):
            gmap.add(depth, pose=pose)
        maps.append(gmap)
    return maps


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--json", help="write the results here")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="only the pairs, register against small_gicp at 0.1 m, and odometry (exploring)",
    )
    args = parser.parse_args(argv)
    data = _common.shared_data()
    if data is None:
        sys.exit("the shared TUM frames are needed ($IHGMM_DATA or ../shared/data)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = read_tum_folder(data / "tum_fr1_xyz")
    interp = interpolated_poses(data / "tum_fr1_xyz", [f.timestamp for f in frames])
    transformer = DepthMapTransformer.from_intrinsics("tum_fr1")
    models = [IHGaussianMixture().fit(transformer.fit_transform(f.depth)) for f in frames]
    warnings.simplefilter("ignore", RegistrationWarning)
    register(models[0], models[1], global_search=True)  # compile / load the kernels
    results = dict(
        machine=dict(
            cpu=_common.cpu_model(),
            python=platform.python_version(),
            # the load when the timed runs start (1 or less: an otherwise idle machine)
            loadavg_start=list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        ),
        settings=dict(repeats=args.repeats, trials=args.trials, threads=1),
        pairs=pairs_table(frames, models, args.repeats, args.quick, interp),
        odometry=odometry(frames, models, interp),
    )
    if args.quick:
        return results
    A, B = maps_of([f.depth for f in frames], [f.pose for f in frames], "tum_fr1")
    results["two_maps_tum"] = two_maps(A, B, np.eye(4), args.trials, 0)
    print(f"two maps TUM: {results['two_maps_tum']}", file=sys.stderr)
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(30, seed=0)
    A, B = maps_of(
        seq.depth, seq.poses, Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    )
    results["two_maps_synthetic"] = two_maps(A, B, np.eye(4), args.trials, 1)
    print(f"two maps synthetic: {results['two_maps_synthetic']}", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    return results


if __name__ == "__main__":
    main()
