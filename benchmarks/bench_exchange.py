"""Measure the tables of docs/exchange.rst: wire precision and rendering.

Writes one JSON (default ``benchmarks/results/exchange.json``), from which
``docs/_ext/exchange_tables.py`` builds the tables when the documentation is built::

    python benchmarks/bench_exchange.py [--json PATH] [--quick]

Data: the 30 shared TUM fr1/xyz frames (skipped when ``$IHGMM_DATA`` /
``../shared/data`` is absent) and 10 frames of ``make_depth_sequence(seed=0)``
(``--quick``: 5 and 3). Every model is ``IHGaussianMixture()`` fitted on the frame's
0.1 m voxel-filtered points. R is ``reconstruction_accuracy`` and H the mean
log-likelihood of the points (``score``).

- ``wire``: per frame, the model encoded with ``to_bytes(precision)``, decoded with
  ``from_bytes`` and scored on the frame's camera-frame points (means over frames).
- ``render``: each frame's model rendered from the identity pose with the frame's
  intrinsics at 640x480 and compared with the original depth over the pixels valid
  in both (MAE, RMSE), with the share of valid pixels left empty and of rendered
  pixels where the original has none; render time per frame (median, ms; in the JSON
  only: speed is measured as same-process ratios by ``run_benchmarks.py``).

The fusion of frames into a map is measured by ``benchmarks/bench_fusion.py``.
"""

import _common  # noqa: I001  (first: one thread everywhere, set before numpy loads)

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, render_depth  # noqa: E402
from sklearn_ihgmm.datasets import make_depth_sequence  # noqa: E402
from sklearn_ihgmm.io import read_tum_folder  # noqa: E402
from sklearn_ihgmm.metrics import reconstruction_accuracy  # noqa: E402

PRECISIONS = ("float64", "float32", "float16")
RENDERS = (
    ("mode", 3.0),
    ("mode", 2.5),
    ("mode", 2.0),
    ("first", 3.0),
    ("first", 2.0),
    ("entry", 3.0),
    ("entry", 2.0),
)


def machine():
    cpu = _common.cpu_model()
    import numba
    import sklearn

    import sklearn_ihgmm

    return {
        "cpu": cpu,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "sklearn": sklearn.__version__,
        "sklearn_ihgmm": sklearn_ihgmm.__version__,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def data_sets(quick):
    """``(key, title, frames)`` with frames as ``(depth, pose, camera)``."""
    sets = []
    data = _common.shared_data()
    if data is not None:
        tum = read_tum_folder(data / "tum_fr1_xyz", max_frames=5 if quick else 30)
        cam = dict(_common.TUM)
        sets.append(("tum", "TUM fr1/xyz", [(f.depth, f.pose, cam) for f in tum]))
    seq = make_depth_sequence(3 if quick else 10, seed=0)
    cam = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy, depth_scale=seq.depth_scale)
    sets.append(
        (
            "synthetic",
            "synthetic, make_depth_sequence (seed 0)",
            [(d, p, cam) for d, p in zip(seq.depth, seq.poses)],
        )
    )
    return sets


def fit_frames(frames):
    out = []
    for depth, _, cam in frames:
        points = DepthMapTransformer(**cam).fit_transform(depth)  # camera frame
        out.append((points, IHGaussianMixture().fit(points)))
    return out


def measure_wire(fitted):
    rows = {"fitted": {"bytes": [], "R": [], "H": []}}
    rows.update({p: {"bytes": [], "R": [], "H": []} for p in PRECISIONS})
    for points, gmm in fitted:
        rows["fitted"]["R"].append(reconstruction_accuracy(points, gmm))
        rows["fitted"]["H"].append(gmm.score(points))
        for precision in PRECISIONS:
            blob = gmm.to_bytes(precision)
            back = IHGaussianMixture.from_bytes(blob)
            rows[precision]["bytes"].append(len(blob))
            rows[precision]["R"].append(reconstruction_accuracy(points, back))
            rows[precision]["H"].append(back.score(points))
    out = {}
    for name, r in rows.items():
        out[name] = {
            "bytes_mean": float(np.mean(r["bytes"])) if r["bytes"] else None,
            "R_mean": float(np.mean(r["R"])),
            "H_mean": float(np.mean(r["H"])),
            "H_max_loss": float(np.max(np.array(rows["fitted"]["H"]) - r["H"])),
        }
    return out


def measure_render(frames, fitted):
    out = {}
    for method, n_sigma in RENDERS:
        mae, rmse, empty, over, ms = [], [], [], [], []
        for (depth, _, cam), (_, gmm) in zip(frames, fitted):
            h, w = depth.shape
            start = time.perf_counter()
            rendered = render_depth(
                gmm,
                cam["fx"],
                cam["fy"],
                cam["cx"],
                cam["cy"],
                width=w,
                height=h,
                n_sigma=n_sigma,
                method=method,
            )
            ms.append(1e3 * (time.perf_counter() - start))
            original = depth / cam["depth_scale"]
            valid, drawn = original > 0, rendered > 0
            both = valid & drawn
            err = rendered[both] - original[both]
            mae.append(np.abs(err).mean())
            rmse.append(np.sqrt((err**2).mean()))
            empty.append((valid & ~drawn).sum() / max(valid.sum(), 1))
            over.append((drawn & ~valid).sum() / max(drawn.sum(), 1))
        out[f"{method} {n_sigma:g}"] = {
            "method": method,
            "n_sigma": n_sigma,
            "MAE": float(np.mean(mae)),
            "RMSE": float(np.mean(rmse)),
            "empty": float(np.mean(empty)),
            "overfilled": float(np.mean(over)),
            "ms_median": float(np.median(ms)),
        }
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "exchange.json"))
    parser.add_argument("--quick", action="store_true", help="a few frames per data set")
    args = parser.parse_args(argv)
    results = {
        "machine": machine(),
        "settings": {"quick": args.quick, "voxel_size": 0.1},
        "wire": {},
        "render": {},
    }
    for key, title, frames in data_sets(args.quick):
        print(f"{title}: {len(frames)} frames", file=sys.stderr)
        fitted = fit_frames(frames)
        render_depth(fitted[0][1], 500.0, 500.0, 319.5, 239.5)  # compile before timing
        meta = {
            "title": title,
            "n_frames": len(frames),
            "components_mean": float(np.mean([g.n_components_ for _, g in fitted])),
            "points_mean": float(np.mean([len(p) for p, _ in fitted])),
        }
        results["wire"][key] = {**meta, "rows": measure_wire(fitted)}
        results["render"][key] = {**meta, "rows": measure_render(frames, fitted)}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    tmp.replace(path)
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
