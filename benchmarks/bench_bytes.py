"""Bytes per frame and depth error: a GMM next to what a robot could send instead.

    python benchmarks/bench_bytes.py [--json benchmarks/results/bytes.json]
                                     [--plot docs/_static/bytes.png] [--frames N]

On the shared TUM fr1/xyz (30), ICL-NUIM (5) and Redwood (5) frames, every option is
encoded, decoded and rendered back into the frame's camera, and compared with the
frame's own depth image over its valid pixels (MAE, RMSE, median absolute error, share
of valid pixels the render leaves empty, share of rendered pixels where the frame has
no measurement):

- the depth image: raw uint16, the PNG as stored, the PNG re-encoded at Pillow's best
  level (``optimize=True``), zstd (``zstandard``, level 19) of the raw image, and the
  lossless depth codecs JPEG-XL (``imagecodecs``, lossless, default effort) and JPEG-LS
  (lossless); decoded images are compared as they are;
- the point cloud: the 0.1 m voxel-filtered points as float32, and Google Draco
  (``DracoPy``, compression level 7) at 1 mm, 5 mm and 1 cm quantisation steps of the
  filtered and of the full cloud (every valid pixel); decoded clouds are rendered by
  projecting their points into a z-buffer, one pixel each, and as squares the size of
  a cell seen at the point's depth ("splat": the 0.1 m voxel for filtered clouds, the
  quantisation step for full ones);
- the GMM (``IHGaussianMixture()`` on the filtered points) at float32, float16 and
  quantized, and each after zstd; rendered with ``render_depth`` (mode, 3 sigma); R is
  ``reconstruction_accuracy`` on the filtered points.

Then the 30 TUM frames as a 30 Hz stream: kilobits per second of each option, and of a
``GaussianMixtureMap`` fused from the frames with their ground-truth poses sent as
deltas (``delta(previous version)`` after each frame) or whole after each frame. And the
quantised record's change of R and mean log-likelihood (nats/point, on the filtered
points) against the float64 model, per data set.

The JSON feeds the docs page ``docs/bytes.rst`` (table) and the plot.
"""

from _common import cpu_model, shared_data  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import datetime  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

VOXEL = 0.1
ZSTD_LEVEL = 19
DRACO_STEPS = {"1 mm": 0.001, "5 mm": 0.005, "1 cm": 0.01}
STREAM_HZ = 30
DATASETS = {  # key in datasets.json -> title
    "tum_fr1_xyz": "TUM fr1/xyz (real Kinect v1)",
    "synthetic_iclnuim_livingroom": "ICL-NUIM living room (rendered)",
    "synthetic_redwood_livingroom1": "Redwood living room 1 (rendered, noise)",
}


# ------------------------------------------------------------------ rendering
def zbuffer(points, cam, width, height, splat=None):
    """Depth image (metres, 0 = empty) of points seen by the camera, nearest wins.

    ``splat``: each point covers a square of side ``fx * splat / z`` pixels (at least
    one), else one pixel.
    """
    z = points[:, 2]
    keep = z > 1e-6
    p, z = points[keep], z[keep]
    u = np.rint(cam.fx * p[:, 0] / z + cam.cx).astype(np.int64)
    v = np.rint(cam.fy * p[:, 1] / z + cam.cy).astype(np.int64)
    out = np.full(height * width, np.inf)
    if splat is None:
        radius = np.zeros(z.shape[0], dtype=np.int64)
    else:
        radius = np.maximum(np.rint(0.5 * cam.fx * splat / z - 0.5), 0).astype(np.int64)
    for r in np.unique(radius):
        sel = radius == r
        off = np.arange(-r, r + 1)
        du, dv = np.meshgrid(off, off)
        uu = (u[sel, None] + du.ravel()).ravel()
        vv = (v[sel, None] + dv.ravel()).ravel()
        zz = np.repeat(z[sel], du.size)
        ok = (uu >= 0) & (uu < width) & (vv >= 0) & (vv < height)
        np.minimum.at(out, vv[ok] * width + uu[ok], zz[ok])
    out[~np.isfinite(out)] = 0.0
    return out.reshape(height, width)


def depth_error(rendered, reference):
    """MAE, RMSE, median absolute error (m) on pixels valid in both; share of the valid
    pixels missed; share of the rendered pixels where the reference has no measurement."""
    valid = reference > 0
    filled = rendered > 0
    both = valid & filled
    err = np.abs(rendered[both] - reference[both])
    return {
        "mae": float(err.mean()) if err.size else None,
        "rmse": float(np.sqrt(np.mean(err**2))) if err.size else None,
        "median": float(np.median(err)) if err.size else None,
        "missed": float(1 - both.sum() / valid.sum()),
        "extra": float((filled & ~valid).sum() / max(filled.sum(), 1)),
    }


# ------------------------------------------------------------------ encoders
def png_bytes(depth, **kw):
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(depth).save(buf, format="PNG", **kw)
    return buf.getvalue()


def png_decode(blob):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(blob))).astype(np.uint16)


def zstd(blob):
    import zstandard

    return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(blob)


def unzstd(blob):
    import zstandard

    return zstandard.ZstdDecompressor().decompress(blob)


def draco(points, step):
    """Draco bytes of a cloud on a grid of ``step`` metres, and the decoded points."""
    import DracoPy

    lo = points.min(axis=0)
    extent = float((points.max(axis=0) - lo).max())
    bits = max(int(np.ceil(np.log2(extent / step + 1))), 1)
    blob = DracoPy.encode(
        points.astype(np.float32),
        quantization_bits=bits,
        quantization_range=step * (2**bits - 1),
        quantization_origin=lo.astype(np.float32),
        compression_level=7,
    )
    return blob, np.asarray(DracoPy.decode(blob).points, dtype=np.float64)


# ------------------------------------------------------------------ one frame
def frame_rows(depth, path, cam):
    """{option: (group, bytes, rendered depth in metres or None, model or None)}."""
    import imagecodecs

    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm._wire import from_bytes
    from sklearn_ihgmm.depth import depth_to_points, voxel_filter
    from sklearn_ihgmm.render import render_depth

    height, width = depth.shape
    scale = cam.depth_scale
    rows = {}

    def image(name, blob, decoded):
        assert np.array_equal(decoded, depth), name  # lossless: checked, not assumed
        rows[name] = ("depth image", len(blob), decoded / scale, None)

    raw = depth.astype("<u2").tobytes()
    image("raw uint16", raw, np.frombuffer(raw, "<u2").reshape(depth.shape))
    stored = Path(path).read_bytes()
    image("PNG as stored", stored, png_decode(stored))
    best = png_bytes(depth, optimize=True)
    image("PNG best level", best, png_decode(best))
    z = zstd(raw)
    image(f"zstd {ZSTD_LEVEL} of raw", z, np.frombuffer(unzstd(z), "<u2").reshape(depth.shape))
    jxl = imagecodecs.jpegxl_encode(depth, lossless=True)
    image("JPEG-XL lossless", jxl, imagecodecs.jpegxl_decode(jxl))
    jls = imagecodecs.jpegls_encode(depth)
    image("JPEG-LS lossless", jls, imagecodecs.jpegls_decode(jls))

    full = depth_to_points(depth, cam.fx, cam.fy, cam.cx, cam.cy, scale)
    filtered = voxel_filter(full, VOXEL)
    f32 = filtered.astype("<f4").tobytes()
    pts = np.frombuffer(f32, "<f4").reshape(-1, 3).astype(np.float64)
    rows["filtered float32"] = ("point cloud", len(f32), zbuffer(pts, cam, width, height), None)
    rows["filtered float32, splat"] = (
        "point cloud",
        len(f32),
        zbuffer(pts, cam, width, height, VOXEL),
        None,
    )
    for label, step in DRACO_STEPS.items():
        blob, back = draco(filtered, step)
        rows[f"Draco {label} filtered"] = (
            "point cloud",
            len(blob),
            zbuffer(back, cam, width, height),
            None,
        )
        rows[f"Draco {label} filtered, splat"] = (
            "point cloud",
            len(blob),
            zbuffer(back, cam, width, height, VOXEL),
            None,
        )
        blob, back = draco(full, step)
        rows[f"Draco {label} full"] = (
            "point cloud",
            len(blob),
            zbuffer(back, cam, width, height),
            None,
        )
        rows[f"Draco {label} full, splat"] = (
            "point cloud",
            len(blob),
            zbuffer(back, cam, width, height, step),
            None,
        )

    gmm = IHGaussianMixture().fit(filtered)
    for precision in ("float32", "float16", "quantized"):
        blob = gmm.to_bytes(precision)
        model = IHGaussianMixture.from_params(*from_bytes(blob))
        rendered = render_depth(model, cam.fx, cam.fy, cam.cx, cam.cy, width, height)
        rows[f"GMM {precision}"] = ("GMM", len(blob), rendered, model)
        rows[f"GMM {precision} + zstd"] = ("GMM", len(zstd(blob)), rendered, model)
    return rows, filtered, gmm


def quantized_change(filtered, gmm):
    """(change of R, change of mean log-likelihood) of the quantised record vs float64."""
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    back = IHGaussianMixture.from_bytes(gmm.to_bytes("quantized"))
    return (
        reconstruction_accuracy(filtered, back) - reconstruction_accuracy(filtered, gmm),
        back.score(filtered) - gmm.score(filtered),
    )


# ------------------------------------------------------------------ runs
def run_dataset(folder, meta, n_frames=None):
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.io import read_depth_png
    from sklearn_ihgmm.metrics import reconstruction_accuracy

    cam = Intrinsics(meta["fx"], meta["fy"], meta["cx"], meta["cy"], meta["depth_units_per_metre"])
    paths = sorted((folder / "depth").glob("*.png"))[:n_frames]
    per_option, dR, dLL, comps = {}, [], [], []
    for path in paths:
        depth = read_depth_png(path)
        rows, filtered, gmm = frame_rows(depth, path, cam)
        comps.append(gmm.n_components_)
        reference = depth / cam.depth_scale
        for name, (group, nbytes, rendered, model) in rows.items():
            rec = per_option.setdefault(name, {"group": group, "bytes": [], "errors": [], "R": []})
            rec["bytes"].append(nbytes)
            rec["errors"].append(depth_error(rendered, reference))
            if model is not None:
                rec["R"].append(reconstruction_accuracy(filtered, model))
        a, b = quantized_change(filtered, gmm)
        dR.append(a)
        dLL.append(b)
    options = {}
    raw_bytes = np.mean(per_option["raw uint16"]["bytes"])
    for name, rec in per_option.items():

        def mean(key, rec=rec):
            values = [e[key] for e in rec["errors"] if e[key] is not None]
            return float(np.mean(values)) if values else None

        options[name] = {
            "group": rec["group"],
            "bytes_mean": float(np.mean(rec["bytes"])),
            "bytes_min": int(np.min(rec["bytes"])),
            "bytes_max": int(np.max(rec["bytes"])),
            "share_of_raw": float(np.mean(rec["bytes"]) / raw_bytes),
            "mae": mean("mae"),
            "rmse": mean("rmse"),
            "median": mean("median"),
            "missed": mean("missed"),
            "extra": mean("extra"),
            "R": float(np.mean(rec["R"])) if rec["R"] else None,
        }
    quant = {
        "dR_max_abs": float(np.max(np.abs(dR))),
        "dR_mean": float(np.mean(dR)),
        "dLL_max_abs": float(np.max(np.abs(dLL))),
        "dLL_mean": float(np.mean(dLL)),
    }
    return {
        "n_frames": len(paths),
        "components_mean": float(np.mean(comps)),
        "options": options,
        "quantized_vs_float64": quant,
    }


def run_stream(folder, tum_options, n_frames=None):
    """kbit/s of every option at 30 Hz, and of a fused map sent as deltas or whole."""
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer
    from sklearn_ihgmm.fusion import GaussianMixtureMap
    from sklearn_ihgmm.io import read_tum_folder

    kbit = {
        name: rec["bytes_mean"] * 8 * STREAM_HZ / 1000
        for name, rec in tum_options.items()
        if not name.endswith(", splat")
    }  # same bytes as the row without the splat
    out = {"hz": STREAM_HZ, "kbit_s": kbit}
    with warnings.catch_warnings():  # the shared folder is a 30-frame part of the listing
        warnings.simplefilter("ignore", UserWarning)
        frames = read_tum_folder(folder, max_frames=n_frames)
    if not hasattr(GaussianMixtureMap, "delta") or any(f.pose is None for f in frames):
        return out
    transformer = DepthMapTransformer.from_intrinsics(Intrinsics.preset("tum_fr1"))
    gmap = GaussianMixtureMap()
    deltas, whole, whole_q = [], [], []
    before = 0  # the receiver's version: 0, the empty map, before the first frame
    for frame in frames:
        model = IHGaussianMixture().fit(transformer.fit_transform(frame.depth))
        gmap.add(model, pose=frame.pose)
        deltas.append(len(gmap.delta(before)))
        before = gmap.version_
        whole.append(len(gmap.to_bytes("float32")))
        whole_q.append(len(gmap.to_bytes("quantized")))
    out["map"] = {
        "components_final": int(gmap.n_components_),
        "delta_bytes_mean": float(np.mean(deltas)),
        "whole_float32_bytes_mean": float(np.mean(whole)),
        "whole_quantized_bytes_mean": float(np.mean(whole_q)),
    }
    out["kbit_s"]["map deltas (float64)"] = np.mean(deltas) * 8 * STREAM_HZ / 1000
    out["kbit_s"]["whole map float32 each frame"] = np.mean(whole) * 8 * STREAM_HZ / 1000
    out["kbit_s"]["whole map quantized each frame"] = np.mean(whole_q) * 8 * STREAM_HZ / 1000
    return out


def machine():
    import DracoPy  # noqa: F401
    import imagecodecs
    import zstandard

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "imagecodecs": imagecodecs.__version__,
        "zstandard": zstandard.__version__,
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }


# ------------------------------------------------------------------ plot
LABELLED = (
    "raw uint16",
    "PNG as stored",
    "JPEG-XL lossless",
    "filtered float32",
    "filtered float32, splat",
    "Draco 1 cm filtered, splat",
    "Draco 5 mm full",
    "Draco 5 mm full, splat",
    "GMM float32",
    "GMM quantized",
)


def plot(results, path):
    """Bytes per frame against RMSE and against missed pixels, per option, from the JSON."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"depth image": "tab:blue", "point cloud": "tab:orange", "GMM": "tab:green"}
    markers = dict(zip(results["datasets"], "os^"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharex=True)
    for key, ds in results["datasets"].items():
        for name, rec in ds["options"].items():
            splat = name.endswith(", splat")
            for ax, y in zip(axes, (max(rec["rmse"] or 0, 1e-4), 100 * rec["missed"])):
                ax.scatter(
                    rec["bytes_mean"],
                    y,
                    marker=markers[key],
                    s=28,
                    alpha=0.85,
                    facecolors="none" if splat else colours[rec["group"]],
                    edgecolors=colours[rec["group"]],
                )
                if key == "tum_fr1_xyz" and name in LABELLED:
                    ax.annotate(
                        name,
                        (rec["bytes_mean"], y),
                        fontsize=6,
                        xytext=(3, 3),
                        textcoords="offset points",
                    )
    for group, colour in colours.items():
        axes[1].scatter([], [], c=colour, label=group)
    axes[1].scatter([], [], facecolors="none", edgecolors="grey", label="splat render")
    for key, m in markers.items():
        axes[1].scatter([], [], c="grey", marker=m, label=DATASETS.get(key, key))
    for ax in axes:
        ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("bytes per frame (mean)")
    axes[0].set_yscale("log")
    axes[0].set_ylabel(
        "RMSE of the rendered depth (m), pixels valid in both\n(lossless codecs drawn at 1e-4)"
    )
    axes[1].set_ylabel("valid pixels the render leaves empty (%)")
    axes[1].legend(fontsize=7, loc="center right")
    fig.suptitle("What a depth frame costs on the link, and what comes back (labels: TUM fr1/xyz)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default="benchmarks/results/bytes.json")
    parser.add_argument("--plot", default="docs/_static/bytes.png")
    parser.add_argument("--frames", type=int, default=None, help="at most N frames a data set")
    args = parser.parse_args(argv)
    data = shared_data()
    if data is None:
        raise SystemExit("the shared frames are absent (../shared/data or $IHGMM_DATA)")
    meta = json.loads((data / "datasets.json").read_text())
    start = time.perf_counter()
    results = {
        "machine": machine(),
        "settings": {
            "voxel_size": VOXEL,
            "zstd_level": ZSTD_LEVEL,
            "draco_compression_level": 7,
            "render": "mode, n_sigma 3",
            "command": "python benchmarks/bench_bytes.py",
        },
        "datasets": {},
    }
    for key, title in DATASETS.items():
        folder = data / meta[key].get("dir", key)
        results["datasets"][key] = dict(title=title, **run_dataset(folder, meta[key], args.frames))
        print(
            f"{title}: {results['datasets'][key]['n_frames']} frames "
            f"({time.perf_counter() - start:.0f} s)",
            flush=True,
        )
    results["stream"] = run_stream(
        data / "tum_fr1_xyz", results["datasets"]["tum_fr1_xyz"]["options"], args.frames
    )
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    plot(results, args.plot)
    for ds in results["datasets"].values():
        print(
            f"\n{ds['title']} ({ds['n_frames']} frames, {ds['components_mean']:.1f} "
            "components a frame)"
        )
        print(
            f"{'option':<32} {'bytes':>9} {'MAE m':>8} {'RMSE m':>8} {'median':>8} "
            f"{'missed':>7} {'extra':>7} {'R':>6}"
        )
        for name, r in ds["options"].items():

            def f(v, fmt):
                return format(v, fmt) if v is not None else "--"

            print(
                f"{name:<32} {r['bytes_mean']:>9.0f} {f(r['mae'], '8.4f')} "
                f"{f(r['rmse'], '8.4f')} {f(r['median'], '8.4f')} "
                f"{100 * r['missed']:>6.1f}% {100 * r['extra']:>6.1f}% {f(r['R'], '6.3f')}"
            )
        q = ds["quantized_vs_float64"]
        print(
            f"quantized vs float64: |dR| max {q['dR_max_abs']:.4f} (mean {q['dR_mean']:+.5f}), "
            f"|dLL| max {q['dLL_max_abs']:.4f} nats/point (mean {q['dLL_mean']:+.5f})"
        )
    print(f"\nTUM fr1/xyz at {STREAM_HZ} Hz, kbit/s:")
    for name, v in results["stream"]["kbit_s"].items():
        print(f"  {name:<34} {v:>10.1f}")
    print(
        f"\n{results['machine']['cpu']}; {time.perf_counter() - start:.0f} s; "
        f"-> {args.json}, {args.plot}"
    )


if __name__ == "__main__":
    main()
