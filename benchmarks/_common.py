"""What the benchmark scripts share: one thread everywhere, and the shared frames.

Import it before numpy (``import _common``; a script's own folder is on the
path): it sets the thread counts of BLAS, OpenMP and numba to 1.
"""

import os
from pathlib import Path

THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
for _var in THREAD_VARS:
    os.environ[_var] = "1"

#: The TUM fr1 camera (pixels) and depth scale (PNG units per metre).
TUM = dict(fx=517.3, fy=516.5, cx=318.6, cy=255.3, depth_scale=5000.0)


def shared_data():
    """``$IHGMM_DATA``, else ``../shared/data`` beside the repository, or None if absent."""
    env = os.environ.get("IHGMM_DATA")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return path if path.is_dir() else None


def shared_sets(data):
    """``(key, camera, depth paths)`` of each shared data set below ``data``: the
    camera as ``DepthMapTransformer`` keywords, the paths sorted (time order)."""
    import json

    for key, meta in json.loads((data / "datasets.json").read_text()).items():
        camera = dict(
            fx=meta["fx"],
            fy=meta["fy"],
            cx=meta["cx"],
            cy=meta["cy"],
            depth_scale=meta["depth_units_per_metre"],
        )
        yield key, camera, sorted((data / meta.get("dir", key)).glob(meta["depth_glob"]))


def cpu_model():
    """The CPU's model name from ``lscpu``, else what ``platform`` knows."""
    import platform
    import subprocess

    fallback = platform.processor() or platform.machine() or "unknown"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    except OSError:
        return fallback
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return fallback


def best_ms(fn, repeats):
    """The best of ``repeats`` calls of ``fn()``, in milliseconds."""
    import time

    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return 1e3 * best


def tum_depths(data):
    """The shared TUM fr1/xyz depth images below ``data``, in time order."""
    from sklearn_ihgmm.io import read_depth_png

    return [read_depth_png(p) for p in sorted((data / "tum_fr1_xyz" / "depth").glob("*.png"))]
