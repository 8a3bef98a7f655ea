"""The benchmark suite: IH-GMM against baseline mixtures, per data set, one command.

    python benchmarks/run_benchmarks.py [--quick] [--json out.json] [--compare old.json]

For every data set (the shared TUM fr1/xyz, ICL-NUIM and Redwood frames when
../shared/data or $IHGMM_DATA is present, and the package's dense synthetic
scene) and every method it prints the median and spread of the milliseconds
per frame, the components K, the reconstruction accuracy R, the coverage
rate, the compression rate (10 float32 per component over 3 float32 per
filtered point) and each method's time over IH-GMM's ("E" criterion,
fit only) on the same frames. Then the start-up costs: import time, first
fit in a fresh process with a warm and a cold numba cache, and the peak extra
memory of one 640x480 frame end to end.

Everything runs single-threaded (BLAS, OpenMP and numba threads set to 1
before numpy is imported; threadpoolctl too when installed), in one process,
after a warm-up. Each frame is timed best-of-n (n = --repeats for IH-GMM,
fewer for the slow baselines, within a time budget); the table gives the
median over frames and the min-max over frames.

``--json`` writes all numbers, the machine and a "reference" block (mean R of
IH-GMM "E" per data set); ``--compare old.json`` prints the R change per data
set against an earlier run and flags changes over 0.005. See README.md here.
"""

from _common import THREAD_VARS  # noqa: I001  (first: one thread, set before numpy loads)

import os  # noqa: E402

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import sklearn_ihgmm  # noqa: E402
from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.datasets import make_dense_cloud  # noqa: E402
from sklearn_ihgmm.depth import DepthMapTransformer, voxel_filter  # noqa: E402
from sklearn_ihgmm.io import read_depth_png  # noqa: E402
from sklearn_ihgmm.metrics import coverage_rate, reconstruction_accuracy  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import baselines  # noqa: E402
import speed_of_light  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
VOXEL = 0.1
CRITERIA = ("E", "aic", "bic")
REFERENCE_METHOD = "IH-GMM E fit"  # ratios and the reference R are against this
R_TOLERANCE = 0.005
SLOW_FRAME_SECONDS = 10.0  # --quick drops a baseline after a frame slower than this
DENSE_SEEDS = {"quick": (0,), "full": (0, 1, 2)}
SHARED_FRAMES = {"quick": 3, "full": None}  # None: all of them


# ====================================================================== data
@dataclass
class Frame:
    id: str  # the image's file name, or "seed<n>"
    X: np.ndarray  # the voxel-filtered points, what the fit sees
    source: object  # the depth image, or the raw cloud of the dense scene
    prepare: object  # source -> X (DepthMapTransformer.transform or voxel_filter)


@dataclass
class Dataset:
    key: str
    title: str
    frames: list
    note: str = ""


def shared_data_dir():
    """$IHGMM_DATA, else ../shared/data from the repository root; None if absent."""
    env = os.environ.get("IHGMM_DATA")
    path = Path(env) if env else REPO.parent / "shared" / "data"
    return path if (path / "datasets.json").is_file() else None


def load_shared(data_dir, limit):
    """One Dataset per entry of datasets.json whose folder has depth frames."""
    index = json.loads((data_dir / "datasets.json").read_text())
    out = []
    for key, meta in index.items():
        paths = sorted((data_dir / meta.get("dir", key)).glob(meta["depth_glob"]))[:limit]
        if not paths:
            print(f"[skip] {key}: no frames in {data_dir / meta.get('dir', key)}")
            continue
        depths = [read_depth_png(p) for p in paths]
        transformer = DepthMapTransformer(
            meta["fx"],
            meta["fy"],
            meta["cx"],
            meta["cy"],
            meta["depth_units_per_metre"],
            voxel_size=VOXEL,
        ).fit(depths[0])
        frames = [
            Frame(p.name, transformer.transform(d), d, transformer.transform)
            for p, d in zip(paths, depths)
        ]
        out.append(Dataset(key, meta["dataset"].split(",")[0], frames))
    return out


def load_dense(seeds):
    def prepare(raw):
        return voxel_filter(raw, VOXEL)

    frames = []
    for seed in seeds:
        raw = make_dense_cloud(seed=seed)
        frames.append(Frame(f"seed{seed}", prepare(raw), raw, prepare))
    return Dataset(
        "dense_synthetic",
        f"dense synthetic (make_dense_cloud, seeds {list(seeds)})",
        frames,
        "end to end = voxel_filter of the 393k-point cloud + fit",
    )


# ================================================================== methods
@dataclass
class Method:
    name: str
    run: object  # (frame, k_ours) -> fitted mixture
    ours: bool = False
    repeats: int = 0  # 0: the suite's --repeats


def our_method(criterion, end_to_end):
    def run(frame, k_ours):
        X = frame.prepare(frame.source) if end_to_end else frame.X
        return IHGaussianMixture(criterion).fit(X)

    return Method(f"IH-GMM {criterion} {'e2e' if end_to_end else 'fit'}", run, ours=True)


def methods():
    ours = [our_method(c, e2e) for c in CRITERIA for e2e in (True, False)]
    # the reference first: every baseline's K and time ratio use its result
    ours.sort(key=lambda m: m.name != REFERENCE_METHOD)
    return ours + [
        Method("flat EM-GMM (K=ours)", lambda f, k: baselines.flat_em(f.X, k), repeats=1),
        Method("H-EM-GMM (BIC)", lambda f, k: baselines.hierarchical_em(f.X), repeats=2),
        Method("H-K-means (BIC)", lambda f, k: baselines.hierarchical_kmeans(f.X), repeats=2),
        Method("flat K-means (K=ours)", lambda f, k: baselines.flat_kmeans(f.X, k), repeats=3),
    ]


# =================================================================== timing
def timed(fn, repeats, budget=2.0):
    """(best seconds, last result) of up to ``repeats`` calls, stopping early once
    ``budget`` seconds are spent (always at least one call)."""
    best, spent, out = np.inf, 0.0, None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
        if spent > budget:
            break
    return best, out


def warm_up(datasets, method_list):
    """Compile or load every kernel and touch every code path once, untimed."""
    frame = min((f for d in datasets for f in d.frames), key=lambda f: len(f.X))
    for m in method_list:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m.run(frame, 8)


@dataclass
class Record:
    ms: list = field(default_factory=list)
    k: list = field(default_factory=list)
    r: list = field(default_factory=list)
    coverage: list = field(default_factory=list)
    compression: list = field(default_factory=list)
    ratio: list = field(default_factory=list)
    note: str = ""


def measure(dataset, method_list, repeats, quick):
    """{method name: Record} over the frames of one data set."""
    records = {m.name: Record() for m in method_list}
    dropped = set()
    for i, frame in enumerate(dataset.frames):
        k_ours, t_ours = None, None
        for m in method_list:
            if m.name in dropped:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                seconds, model = timed(lambda: m.run(frame, k_ours), m.repeats or repeats)
            if m.name == REFERENCE_METHOD:
                k_ours, t_ours = model.n_components_, seconds
            rec = records[m.name]
            rec.ms.append(1e3 * seconds)
            k = int(model.means_.shape[0])
            rec.k.append(k)
            rec.r.append(float(reconstruction_accuracy(frame.X, model, VOXEL)))
            rec.coverage.append(float(coverage_rate(frame.X, model, VOXEL)))
            rec.compression.append(10 * k / (3 * len(frame.X)))
            rec.ratio.append(seconds / t_ours)
            if quick and not m.ours and seconds > SLOW_FRAME_SECONDS:
                dropped.add(m.name)
                rec.note = (
                    f"--quick: over {SLOW_FRAME_SECONDS:.0f} s a frame, run on "
                    f"{i + 1} of {len(dataset.frames)} frame(s) only"
                )
        print(
            f"  frame {i + 1}/{len(dataset.frames)}: {len(frame.X)} points, K={k_ours}",
            file=sys.stderr,
            flush=True,
        )
    return records


def summarise(rec, frame_ids):
    ms = np.array(rec.ms)
    q1, q3 = np.percentile(ms, [25, 75])
    return {
        "n_frames": len(ms),
        "ms_median": float(np.median(ms)),
        "ms_min": float(ms.min()),
        "ms_max": float(ms.max()),
        "ms_q1": float(q1),
        "ms_q3": float(q3),
        "components_mean": float(np.mean(rec.k)),
        "R_mean": float(np.mean(rec.r)),
        "coverage_mean": float(np.mean(rec.coverage)),
        "compression_mean": float(np.mean(rec.compression)),
        "ratio_to_ours_median": float(np.median(rec.ratio)),
        "note": rec.note,
        "per_frame": {
            "id": frame_ids[: len(ms)],
            "ms": rec.ms,
            "components": rec.k,
            "R": rec.r,
            "coverage": rec.coverage,
        },
    }


# ============================================================ speed of light
SOL_REPEATS = 7  # at least: these rows are ratios of sub-millisecond stages
SOL_ROWS = (
    "plain voxel kernel",
    "transform",
    "transform + fit",
    "pipeline fit",
    "no-op pipeline",
    "transform + fit, skip validation",
    "pipeline fit, skip validation",
    "no-op pipeline, skip validation",
    "fit",
    "EM sweep",
    "2-means sweep",
)


def measure_speed_of_light(dataset, repeats):
    """Per frame of a depth-image data set, interleaved, best of ``repeats`` (ms):
    the product's stages and the least work of each (benchmarks/speed_of_light.py)."""
    from sklearn import config_context
    from sklearn.base import BaseEstimator, TransformerMixin
    from sklearn.pipeline import make_pipeline

    def skipping_validation(fn):  # scikit-learn's public switch (set_config / config_context)
        def run():
            with config_context(skip_parameter_validation=True):
                return fn()

        return run

    class NoOp(TransformerMixin, BaseEstimator):  # scikit-learn's own Pipeline cost
        def fit(self, X, y=None):
            return self

        def transform(self, X):
            return X

    transformer = dataset.frames[0].prepare.__self__
    camera = transformer._camera[:5]
    pipe = make_pipeline(DepthMapTransformer(**transformer.get_params()), IHGaussianMixture())
    noop = make_pipeline(NoOp(), NoOp())
    rows = {name: [] for name in SOL_ROWS}
    for frame in dataset.frames:
        depth, X = frame.source, frame.X
        start = speed_of_light.sweep_inputs(X)
        centres = start[1]
        fns = {
            "plain voxel kernel": lambda: speed_of_light.plain_voxel_means(depth, *camera, VOXEL),
            "transform": lambda: transformer.transform(depth),
            "transform + fit": lambda: IHGaussianMixture().fit(transformer.transform(depth)),
            "pipeline fit": lambda: pipe.fit(depth),
            "no-op pipeline": lambda: noop.fit(depth),
            "fit": lambda: IHGaussianMixture().fit(X),
            "EM sweep": lambda: speed_of_light.em_sweep(X, *start),
            "2-means sweep": lambda: speed_of_light.two_means_sweep(X, centres),
        }
        for name in ("transform + fit", "pipeline fit", "no-op pipeline"):
            fns[f"{name}, skip validation"] = skipping_validation(fns[name])
        fns = {name: fns[name] for name in SOL_ROWS}
        best = {name: np.inf for name in fns}
        for _ in range(max(1, repeats)):  # interleaved: load on the machine hits all alike
            for name, fn in fns.items():
                best[name] = min(best[name], timed(fn, 1)[0])
        for name in fns:
            rows[name].append(1e3 * best[name])
    med = {name: float(np.median(v)) for name, v in rows.items()}
    per_frame = {name: np.array(v) for name, v in rows.items()}
    return {
        "n_frames": len(dataset.frames),
        "ms_median": med,
        "per_frame_ms": {name: list(map(float, v)) for name, v in rows.items()},
        "ratios_median": {  # per frame, then the median over frames
            "transform / plain voxel kernel": float(
                np.median(per_frame["transform"] / per_frame["plain voxel kernel"])
            ),
            "pipeline fit - (transform + fit), ms": float(
                np.median(per_frame["pipeline fit"] - per_frame["transform + fit"])
            ),
            # what is left of it beyond scikit-learn's own two-step Pipeline.fit
            "pipeline fit - (transform + fit) - no-op pipeline, ms": float(
                np.median(
                    per_frame["pipeline fit"]
                    - per_frame["transform + fit"]
                    - per_frame["no-op pipeline"]
                )
            ),
            "pipeline fit - (transform + fit), skip validation, ms": float(
                np.median(
                    per_frame["pipeline fit, skip validation"]
                    - per_frame["transform + fit, skip validation"]
                )
            ),
            "fit / EM sweep": float(np.median(per_frame["fit"] / per_frame["EM sweep"])),
            "fit / 2-means sweep": float(np.median(per_frame["fit"] / per_frame["2-means sweep"])),
        },
    }


def speed_of_light_table(title, sol):
    med, ratios = sol["ms_median"], sol["ratios_median"]
    what = {
        "plain voxel kernel": "least work: one pass, a hash of voxel sums, no exactness",
        "transform": f"{ratios['transform / plain voxel kernel']:.2f} x the plain kernel",
        "transform + fit": "depth image to mixture, as a user calls it",
        "pipeline fit": (
            f"make_pipeline(DepthMapTransformer, IHGaussianMixture).fit: "
            f"{ratios['pipeline fit - (transform + fit), ms']:+.3f} ms"
        ),
        "no-op pipeline": (
            "scikit-learn's Pipeline.fit of two no-op steps; the rest of the Pipeline's "
            f"difference: {ratios['pipeline fit - (transform + fit) - no-op pipeline, ms']:+.3f} ms"
        ),
        "transform + fit, skip validation": (
            "the same in sklearn.config_context(skip_parameter_validation=True)"
        ),
        "pipeline fit, skip validation": (
            f"{ratios['pipeline fit - (transform + fit), skip validation, ms']:+.3f} ms "
            "over transform + fit, both skipping validation"
        ),
        "no-op pipeline, skip validation": "scikit-learn's floor without parameter validation",
        "fit": (
            f"{ratios['fit / EM sweep']:.0f} EM sweeps, "
            f"{ratios['fit / 2-means sweep']:.0f} 2-means sweeps"
        ),
        "EM sweep": "least work: one E+M step, 2 full-covariance components, all points",
        "2-means sweep": "least work: one assignment + update, 2 centres, all points",
    }
    rows = [[name, f"{med[name]:.3f}", what[name]] for name in SOL_ROWS]
    return (
        f"\n## speed of light, {title}: {sol['n_frames']} frame(s), per frame best of n "
        "(interleaved), median over frames\n"
        + table(["stage", "ms", "vs the least work"], rows, ["<", ">", "<"])
    )


def per_frame_speedup(summary, slow, fast):
    """Median over frames of ``slow`` ms / ``fast`` ms (methods of one data set)."""
    a, b = summary.get(slow), summary.get(fast)
    if not a or not b:
        return None
    n = min(len(a["per_frame"]["ms"]), len(b["per_frame"]["ms"]))
    return float(np.median(np.array(a["per_frame"]["ms"][:n]) / np.array(b["per_frame"]["ms"][:n])))


# ================================================================ start-up
CHILD = r"""
import os, sys, json, time
for v in %(vars)r:
    os.environ[v] = "1"
mode, frame_path, cam = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
import numpy as np
depth = np.load(frame_path)
t0 = time.perf_counter()
import sklearn_ihgmm
from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.depth import DepthMapTransformer
t_import = time.perf_counter() - t0
out = {"import_s": t_import}
def e2e(d):
    tr = DepthMapTransformer(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["scale"])
    return IHGaussianMixture().fit(tr.fit_transform(d))
if mode == "first_fit":
    t0 = time.perf_counter(); e2e(depth); out["first_fit_s"] = time.perf_counter() - t0
    t0 = time.perf_counter(); e2e(depth); out["second_fit_s"] = time.perf_counter() - t0
elif mode in ("rss", "tracemalloc"):
    e2e(depth[::8, ::8].copy())  # load every kernel on a tiny image first
    if mode == "rss":
        import resource
        unit = 1 if sys.platform == "darwin" else 1024  # ru_maxrss: bytes / KiB
        def vm(key):  # Linux: current and peak resident set, bytes
            with open("/proc/self/status") as f:
                return next(int(l.split()[1]) * 1024 for l in f if l.startswith(key))
        try:  # reset the peak to the current resident set (Linux >= 4.0)
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
            rss_now = vm("VmRSS")
        except OSError:
            rss_now = None
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit
        e2e(depth)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit
        out.update(rss_before=before, rss_peak_delta=after - before)
        if rss_now is not None:
            out["hwm_delta"] = vm("VmHWM") - rss_now
    else:
        import tracemalloc
        tracemalloc.start()
        e2e(depth)
        out["tracemalloc_peak"] = tracemalloc.get_traced_memory()[1]
print(json.dumps(out))
"""


# Linux carries ru_maxrss over fork + exec: a child started by this (large) process
# would start at our peak. Starting it from a small launcher process avoids that.
LAUNCHER = "import subprocess, sys; sys.exit(subprocess.call(sys.argv[1:]))"


def child(mode, frame_path, cam, env=None):
    env = dict(os.environ if env is None else env)
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            LAUNCHER,
            sys.executable,
            "-c",
            CHILD % {"vars": THREAD_VARS},
            mode,
            str(frame_path),
            json.dumps(cam),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    if proc.returncode:
        raise RuntimeError(f"child {mode} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def startup_frame(tmp, data_dir):
    """A 640x480 depth frame saved as .npy, and its camera: TUM's first, else synthetic."""
    if data_dir is not None and (data_dir / "tum_fr1_xyz").is_dir():
        depth = read_depth_png(sorted((data_dir / "tum_fr1_xyz" / "depth").glob("*.png"))[0])
        cam = dict(fx=517.3, fy=516.5, cx=318.6, cy=255.3, scale=5000.0, name="TUM frame 0")
    else:
        from sklearn_ihgmm.datasets import make_depth_sequence

        seq = make_depth_sequence(1, seed=0)
        depth = seq.depth[0]
        cam = dict(
            fx=seq.fx,
            fy=seq.fy,
            cx=seq.cx,
            cy=seq.cy,
            scale=seq.depth_scale,
            name="make_depth_sequence frame 0",
        )
    path = Path(tmp) / "frame.npy"
    np.save(path, depth)
    return path, cam


def measure_startup(data_dir, quick):
    """Rows of (name, value, unit, detail) for the fresh-process measurements."""
    n = 3 if quick else 7
    with tempfile.TemporaryDirectory() as tmp:
        path, cam = startup_frame(tmp, data_dir)
        child("first_fit", path, cam)  # make sure the in-tree cache is warm
        imports = [child("import", path, cam)["import_s"] for _ in range(n)]
        warm = [child("first_fit", path, cam) for _ in range(max(3, n // 2))]
        cold_env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "empty_cache"))
        cold = child("first_fit", path, cam, cold_env)
        rss = [child("rss", path, cam) for _ in range(3)]
        traced = child("tracemalloc", path, cam)
    med = lambda xs: float(np.median(xs))  # noqa: E731
    return {
        "frame": cam["name"],
        "import_ms": {
            "median": 1e3 * med(imports),
            "min": 1e3 * min(imports),
            "max": 1e3 * max(imports),
            "n": n,
        },
        "first_fit_warm_cache_ms": {
            "median": 1e3 * med([w["first_fit_s"] for w in warm]),
            "min": 1e3 * min(w["first_fit_s"] for w in warm),
            "max": 1e3 * max(w["first_fit_s"] for w in warm),
            "n": len(warm),
            "second_fit_median": 1e3 * med([w["second_fit_s"] for w in warm]),
            "import_median": 1e3 * med([w["import_s"] for w in warm]),
        },
        "first_fit_cold_cache_ms": {
            "value": 1e3 * cold["first_fit_s"],
            "n": 1,
            "second_fit": 1e3 * cold["second_fit_s"],
            "import": 1e3 * cold["import_s"],
        },
        "peak_memory_MiB": {
            "tracemalloc_peak": traced["tracemalloc_peak"] / 2**20,
            "ru_maxrss_delta_median": med([r["rss_peak_delta"] for r in rss]) / 2**20,
            "ru_maxrss_before_median": med([r["rss_before"] for r in rss]) / 2**20,
            "vmhwm_delta_median": (
                med([r["hwm_delta"] for r in rss]) / 2**20
                if all("hwm_delta" in r for r in rss)
                else None
            ),
        },
    }


# ================================================================== output
def table(headers, rows, align=None):
    """A plain-text table: right-aligned columns except the first."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    align = align or ["<"] + [">"] * (len(headers) - 1)
    lines = []
    for j, r in enumerate(cells):
        lines.append("  ".join(f"{c:{a}{w}}" for c, a, w in zip(r, align, widths)).rstrip())
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def dataset_table(title, n_frames, n_points, summary, note=""):
    rows, notes = [], []
    for name, s in summary.items():
        mark = ""
        if s["note"]:
            notes.append(s["note"])
            mark = f" [{len(notes)}]"
        rows.append(
            [
                name + mark,
                s["n_frames"],
                f"{s['ms_median']:.1f}",
                f"{s['ms_min']:.1f}-{s['ms_max']:.1f}",
                f"{s['components_mean']:.1f}",
                f"{s['R_mean']:.3f}",
                f"{s['coverage_mean']:.3f}",
                f"{100 * s['compression_mean']:.2f}",
                f"{s['ratio_to_ours_median']:.2f}",
            ]
        )
    head = ["method", "frames", "ms/frame", "min-max", "K", "R", "cover", "bytes %", "x ours"]
    text = [f"\n## {title}: {n_frames} frame(s), median {n_points:.0f} filtered points"]
    if note:
        text.append(f"({note})")
    text.append(table(head, rows))
    text += [f"[{i + 1}] {n}" for i, n in enumerate(notes)]
    return "\n".join(text)


def startup_table(st):
    imp, warm, cold, mem = (
        st["import_ms"],
        st["first_fit_warm_cache_ms"],
        st["first_fit_cold_cache_ms"],
        st["peak_memory_MiB"],
    )
    rows = [
        [
            "import sklearn_ihgmm (fresh process)",
            f"{imp['median']:.0f} ms",
            f"min-max {imp['min']:.0f}-{imp['max']:.0f}, n={imp['n']}",
        ],
        [
            "first fit, warm numba cache",
            f"{warm['median']:.0f} ms",
            f"min-max {warm['min']:.0f}-{warm['max']:.0f}, n={warm['n']}; second fit "
            f"{warm['second_fit_median']:.1f} ms",
        ],
        [
            "first fit, cold numba cache",
            f"{cold['value'] / 1e3:.1f} s",
            f"n=1 (empty NUMBA_CACHE_DIR); import {cold['import']:.0f} ms, second fit "
            f"{cold['second_fit']:.1f} ms",
        ],
        [
            "peak extra memory, tracemalloc",
            f"{mem['tracemalloc_peak']:.1f} MiB",
            "Python/numpy allocations only (numba NRT arrays are not traced)",
        ],
        [
            "peak extra memory, ru_maxrss delta",
            f"{mem['ru_maxrss_delta_median']:.1f} MiB",
            f"median of 3; process peak before the frame {mem['ru_maxrss_before_median']:.0f} MiB",
        ],
    ]
    if mem["vmhwm_delta_median"] is not None:
        rows.append(
            [
                "peak extra memory, VmHWM delta",
                f"{mem['vmhwm_delta_median']:.1f} MiB",
                "median of 3; peak reset to the current RSS (clear_refs) before the frame",
            ]
        )
    return f"\n## start-up and memory (one 640x480 frame end to end: {st['frame']})\n" + table(
        ["measure", "value", "detail"], rows, ["<", ">", "<"]
    )


# ============================================================== machine info
def machine_info():
    import numba
    import scipy
    import sklearn

    cpu = platform.processor() or platform.machine()
    family = {}
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("vendor_id", "cpu family", "model") and key not in family:
                family[key] = value.strip()
            if key == "model name":
                cpu = value.strip()
                break
    info = {
        "cpu": cpu,
        # one reference file per family: benchmarks/results/reference-<cpu_family>.json
        "cpu_family": "-".join(family.get(k, "?") for k in ("vendor_id", "cpu family", "model"))
        if family
        else platform.machine(),
        "cpu_flags_avx512": _has_flag("avx512f"),
        "cpu_flags_fma": _has_flag("fma"),
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "sklearn": sklearn.__version__,
        "sklearn_ihgmm": sklearn_ihgmm.__version__,
        "sklearn_ihgmm_path": str(Path(sklearn_ihgmm.__file__).parent),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "threads": {v: os.environ[v] for v in THREAD_VARS},
        "git": git_state(),
        # other jobs slow the long baselines more than IH-GMM's best-of-n: say how loaded
        "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    return info


def _has_flag(flag):
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return flag in line.split(":", 1)[1].split()
    return None


def git_state():
    """HEAD of this repository, and whether the imported package is its (modified) tree."""

    def git(*args):
        return subprocess.run(
            ["git", "-C", str(REPO), *args], capture_output=True, text=True, check=False
        ).stdout.strip()

    with contextlib.suppress(OSError):
        commit = git("rev-parse", "HEAD")
        if commit:
            here = Path(sklearn_ihgmm.__file__).resolve().parent == REPO / "sklearn_ihgmm"
            return {
                "repo_head": commit,
                "package_from_repo": here,
                "package_modified": bool(git("status", "--porcelain", "--", "sklearn_ihgmm"))
                if here
                else None,
            }
    return None


@contextlib.contextmanager
def single_threaded():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(limits=1):
        yield


# ================================================================= compare
def common_frame_means(new, old, key):
    """(old mean R, new mean R, n frames) over the frames both runs measured, or None."""
    old_frames = old.get("reference_frames", {}).get(key, {})
    new_frames = new["reference_frames"].get(key, {})
    common = [f for f in new_frames if f in old_frames]
    if not common:
        return None
    return (
        float(np.mean([old_frames[f] for f in common])),
        float(np.mean([new_frames[f] for f in common])),
        len(common),
    )


def compare(new, old_path):
    """Print the change of mean R per data set against an earlier run; count the flags.

    R is compared over the frames both runs measured when the old file has
    per-frame values (so a --quick run compares with a full reference), else
    over each run's frames."""
    old = json.loads(Path(old_path).read_text())
    old_ref, new_ref = old.get("reference", {}), new["reference"]
    rows, flagged = [], 0
    for key in sorted(set(old_ref) | set(new_ref)):
        if key not in old_ref or key not in new_ref:
            rows.append([key, old_ref.get(key, "-"), new_ref.get(key, "-"), "-", "-", "missing"])
            continue
        common = common_frame_means(new, old, key)
        r_old, r_new, n = common if common else (old_ref[key], new_ref[key], "all")
        diff = r_new - r_old
        flag = abs(diff) > R_TOLERANCE
        flagged += flag
        rows.append(
            [
                key,
                n,
                f"{r_old:.4f}",
                f"{r_new:.4f}",
                f"{diff:+.4f}",
                f"CHANGED > {R_TOLERANCE}" if flag else "ok",
            ]
        )
    speed = []
    for key, ds in new["datasets"].items():
        old_ds = old.get("datasets", {}).get(key, {}).get("methods", {})
        now = ds["methods"].get(REFERENCE_METHOD)
        was = old_ds.get(REFERENCE_METHOD)
        if now and was:
            speed.append(
                [
                    key,
                    f"{was['ms_median']:.1f}",
                    f"{now['ms_median']:.1f}",
                    f"{now['ms_median'] / was['ms_median']:.2f}",
                ]
            )
    print(
        f"\n## compare with {old_path} (mean R of {REFERENCE_METHOD} over the frames "
        f"both runs have; flag when |change| > {R_TOLERANCE})"
    )
    print(table(["data set", "frames", "R old", "R new", "change", "status"], rows))
    if speed:
        note = (
            ""
            if old.get("settings", {}).get("mode") == new["settings"]["mode"]
            else " (other mode: other frames, so only a rough guide)"
        )
        print(f"\nms/frame of {REFERENCE_METHOD}, median over each run's frames{note}:")
        print(table(["data set", "ms old", "ms new", "new/old"], speed))
    moved = []
    for key, ds in new["datasets"].items():
        was = old.get("datasets", {}).get(key, {}).get("methods", {}).get(REFERENCE_METHOD)
        now = ds["methods"].get(REFERENCE_METHOD)
        if was and now:
            k_old = dict(zip(was["per_frame"]["id"], was["per_frame"]["components"]))
            k_new = dict(zip(now["per_frame"]["id"], now["per_frame"]["components"]))
            common = [f for f in k_new if f in k_old]
            moved.append([key, len(common), sum(k_old[f] != k_new[f] for f in common)])
    if moved:
        print(f"\ncomponents of {REFERENCE_METHOD} per frame, against the old run:")
        print(table(["data set", "frames", "frames with other K"], moved))
    print(f"{flagged} data set(s) flagged" if flagged else "no R change over the tolerance")
    return flagged


# ==================================================================== main
def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--quick",
        action="store_true",
        help="few frames per data set, fewer repeats; drop a baseline "
        f"after a frame over {SLOW_FRAME_SECONDS:.0f} s",
    )
    p.add_argument("--json", metavar="OUT", help="write all results to this JSON file")
    p.add_argument("--compare", metavar="OLD", help="compare R with an earlier --json file")
    p.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="best-of-n timing per frame for IH-GMM (default 5, --quick 2)",
    )
    p.add_argument(
        "--label",
        default="",
        help="free text stored with the machine info (e.g. what code was run)",
    )
    p.add_argument(
        "--no-startup",
        action="store_true",
        help="skip the fresh-process rows (import, first fit, memory)",
    )
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    mode = "quick" if args.quick else "full"
    repeats = args.repeats or (2 if args.quick else 5)
    info = machine_info()
    info["label"] = args.label
    print(f"# sklearn-ihgmm benchmarks ({mode}), {info['date']}")
    print(
        f"# {info['cpu']}, {info['cores']} cores; Python {info['python']}, numpy "
        f"{info['numpy']}, numba {info['numba']}, scikit-learn {info['sklearn']}; "
        f"1 thread; IH-GMM best of {repeats} per frame"
    )
    print(
        f"# sklearn_ihgmm from {info['sklearn_ihgmm_path']}"
        + (f"; {args.label}" if args.label else "")
    )
    if info["loadavg_start"]:
        print(
            "# load average at the start: " + ", ".join(f"{v:.2f}" for v in info["loadavg_start"])
        )
    data_dir = shared_data_dir()
    datasets = []
    if data_dir is None:
        print("[skip] shared frames: no ../shared/data and no $IHGMM_DATA")
    else:
        datasets += load_shared(data_dir, SHARED_FRAMES[mode])
    datasets.append(load_dense(DENSE_SEEDS[mode]))

    method_list = methods()
    results = {
        "machine": info,
        "settings": {"mode": mode, "repeats": repeats, "voxel_size": VOXEL},
        "datasets": {},
    }
    with single_threaded():
        warm_up(datasets, method_list)
        for ds in datasets:
            print(f"[run] {ds.title}", file=sys.stderr, flush=True)
            ids = [f.id for f in ds.frames]
            summary = {
                name: summarise(rec, ids)
                for name, rec in measure(ds, method_list, repeats, args.quick).items()
            }
            n_points = float(np.median([len(f.X) for f in ds.frames]))
            results["datasets"][ds.key] = {
                "title": ds.title,
                "n_frames": len(ds.frames),
                "points_median": n_points,
                "note": ds.note,
                "methods": summary,
            }
            print(dataset_table(ds.title, len(ds.frames), n_points, summary, ds.note), flush=True)
            speedup = per_frame_speedup(summary, "H-EM-GMM (BIC)", "IH-GMM E e2e")
            if speedup is not None:
                results["datasets"][ds.key]["hem_over_e2e_median"] = speedup
                print(f"H-EM-GMM / IH-GMM E e2e, per frame, median: {speedup:.1f}x")
            if isinstance(getattr(ds.frames[0].prepare, "__self__", None), DepthMapTransformer):
                print(f"[run] speed of light: {ds.title}", file=sys.stderr, flush=True)
                sol = measure_speed_of_light(ds, max(SOL_REPEATS, repeats))
                results["datasets"][ds.key]["speed_of_light"] = sol
                print(speed_of_light_table(ds.title, sol), flush=True)
    print(
        f"\n'x ours': time over {REFERENCE_METHOD} on the same frame (median); "
        "'bytes %': 10 float32 per component / 3 float32 per filtered point."
    )
    if not args.no_startup:
        print("[run] start-up", file=sys.stderr, flush=True)
        results["startup"] = measure_startup(data_dir, args.quick)
        print(startup_table(results["startup"]))
    results["reference"] = {
        key: ds["methods"][REFERENCE_METHOD]["R_mean"] for key, ds in results["datasets"].items()
    }
    results["reference_frames"] = {  # R per frame, so that a --quick run compares too
        key: dict(
            zip(
                ds["methods"][REFERENCE_METHOD]["per_frame"]["id"],
                ds["methods"][REFERENCE_METHOD]["per_frame"]["R"],
            )
        )
        for key, ds in results["datasets"].items()
    }
    if hasattr(os, "getloadavg"):
        info["loadavg_end"] = list(os.getloadavg())
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
        print(f"\nwrote {args.json}")
    if args.compare and compare(results, args.compare):
        sys.exit(1)  # an R change over the tolerance: a failing check


if __name__ == "__main__":
    main()
