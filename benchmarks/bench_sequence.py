"""Frames per second of compress_frames with 1 and 2 workers, in one process.

    python benchmarks/bench_sequence.py

Data: the shared TUM fr1/xyz frames (30), repeated 4 times; else the built-in scene.
"""

from _common import shared_data  # noqa: I001  (first: one thread)

import time  # noqa: E402

from sklearn_ihgmm.camera import Intrinsics  # noqa: E402
from sklearn_ihgmm.sequence import compress_frames  # noqa: E402


def frames():
    data = shared_data()
    tum = data / "tum_fr1_xyz" if data else None
    if tum is not None and tum.is_dir():
        from sklearn_ihgmm.io import read_depth_png

        depths = [read_depth_png(p) for p in sorted((tum / "depth").glob("*.png"))]
        return depths * 4, Intrinsics.preset("tum_fr1"), "TUM fr1/xyz x4"
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(40, seed=0)
    return list(seq.depth), Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale), \
        "built-in scene"


def main():
    depths, camera, name = frames()
    compress_frames(depths[:4], camera, n_jobs=2)  # warm-up both threads
    print(f"{name}: {len(depths)} frames")
    base = None
    for n_jobs in (1, 2):
        best = min(_timed(depths, camera, n_jobs) for _ in range(3))
        fps = len(depths) / best
        base = base or fps
        print(f"n_jobs={n_jobs}: {fps:7.1f} frames/s  ({fps / base:.2f} x one worker)")


def _timed(depths, camera, n_jobs):
    start = time.perf_counter()
    compress_frames(depths, camera, n_jobs=n_jobs, show_progress=False)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
