"""Frames per second of compress_frames with 1 and 2 workers: threads, and Dask.

    python benchmarks/bench_sequence.py [--no-dask]

Data: the shared TUM fr1/xyz frames (30), repeated 4 times; else the built-in scene.
Threads: one process. Dask: a ``LocalCluster`` of 1, then 2 worker processes (one
thread each) through ``compress_frames(..., scheduler=client)``, the images sent
from this process (arrays) or read by the workers (file paths); best of 3 runs
after a warm-up run (the workers load the numba cache once).
"""

from _common import shared_data  # noqa: I001  (first: one thread)

import sys  # noqa: E402
import time  # noqa: E402

from sklearn_ihgmm.camera import Intrinsics  # noqa: E402
from sklearn_ihgmm.sequence import compress_frames  # noqa: E402


def frames():
    data = shared_data()
    tum = data / "tum_fr1_xyz" if data else None
    if tum is not None and tum.is_dir():
        from sklearn_ihgmm.io import read_depth_png

        paths = sorted((tum / "depth").glob("*.png"))
        depths = [read_depth_png(p) for p in paths]
        return depths * 4, Intrinsics.preset("tum_fr1"), "TUM fr1/xyz x4", paths * 4
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(40, seed=0)
    return (
        list(seq.depth),
        Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale),
        "built-in scene",
        None,
    )


def main():
    depths, camera, name, paths = frames()
    compress_frames(depths[:4], camera, n_jobs=2)  # warm-up both threads
    print(f"{name}: {len(depths)} frames")
    base = None
    for n_jobs in (1, 2):
        best = min(_timed(depths, camera, n_jobs) for _ in range(3))
        fps = len(depths) / best
        base = base or fps
        print(f"threads, n_jobs={n_jobs}: {fps:7.1f} frames/s  ({fps / base:.2f} x one worker)")
    if "--no-dask" not in sys.argv:
        dask_rows(depths, camera, paths)


def dask_rows(depths, camera, paths):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("dask: not installed (pip install 'sklearn-ihgmm[dask]')")
        return
    base = {}
    for n_workers in (1, 2):
        with (
            LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            for label, items in (("arrays", depths), ("paths", paths)):
                if items is None:
                    continue
                _timed(items, camera, None, client)  # warm-up: numba caches, imports
                fps = len(items) / min(_timed(items, camera, None, client) for _ in range(3))
                base.setdefault(label, fps)
                print(
                    f"dask, {n_workers} worker process(es), {label}: {fps:7.1f} frames/s  "
                    f"({fps / base[label]:.2f} x one worker)",
                    flush=True,
                )


def _timed(depths, camera, n_jobs, scheduler=None):
    start = time.perf_counter()
    compress_frames(depths, camera, n_jobs=n_jobs, show_progress=False, scheduler=scheduler)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
