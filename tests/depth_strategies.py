"""Hypothesis strategies, independent references and checks for the depth-side input tests."""

import numbers
import os

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image
from scipy.spatial.transform import Rotation

EXAMPLES = int(os.environ.get("IHGMM_SOAK_EXAMPLES", "40"))

FEW = max(5, EXAMPLES // 4)  # for the slow cases (files, GMM fits, rendering)

# derandomised unless soaking: tests/conftest.py
# every health check on (a run with none suppressed passes; the timing ones too)
SETTINGS = dict(deadline=None)

INT_DTYPES = [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64]

FLOAT_DTYPES = [np.float16, np.float32, np.float64]

LEAKS = (
    IndexError,
    ZeroDivisionError,
    KeyError,
    AttributeError,
    OverflowError,
    FloatingPointError,
    UnboundLocalError,
    SystemError,
)


def check_message(exc, *words):
    """The message is a sentence that names the problem (one of ``words``)."""
    msg = str(exc)
    assert len(msg) > 15, msg
    assert not type(exc).__name__.startswith("Typing"), msg  # a numba TypingError
    assert any(w.lower() in msg.lower() for w in words), msg


finite_big = st.floats(-1e308, 1e308, allow_nan=False, allow_infinity=False)

special_floats = st.sampled_from(
    [
        0.0,
        -0.0,
        5e-324,
        -5e-324,
        2.2e-308,
        1e-300,
        1e-30,
        1.0,
        1e30,
        1e300,
        1.7e308,
        -1.0,
        -1e30,
        np.nan,
        np.inf,
        -np.inf,
    ]
)

# a camera parameter: in range, at and beyond the bounds, or not a number at all
param = st.one_of(
    st.floats(0.01, 2000.0),
    st.floats(0.01, 2000.0),
    special_floats,
    st.integers(-5, 5000),
    st.sampled_from(
        [
            10**400,
            -(10**400),
            True,
            None,
            "525",
            np.float32(500.0),
            np.int64(300),
            [500.0],
            complex(1, 1),
        ]
    ),
)


@st.composite
def depth_images(draw, max_side=24):
    """Depth images of every dtype and layout, with invalid and extreme values."""
    dtype = draw(
        st.sampled_from(
            INT_DTYPES + FLOAT_DTYPES + [np.float64] * 3 + [bool, object, np.complex128]
        )
    )
    h = draw(st.sampled_from([0, 1, 1, 2, 3]) | st.integers(1, max_side))
    w = draw(st.sampled_from([0, 1, 1, 2, 3]) | st.integers(1, max_side))
    fill = draw(st.sampled_from(["random", "zeros", "single", "extreme", "constant"]))
    if dtype in (bool, object, np.complex128):
        img = np.asarray(draw(arrays(np.float64, (h, w), elements=st.floats(0, 9000))))
        img = img.astype(dtype)
    else:
        dt = np.dtype(dtype)
        if dt.kind == "f":
            finfo = np.finfo(dt)
            elements = st.one_of(
                st.floats(0, 20000, width=dt.itemsize * 8),
                st.sampled_from(
                    [
                        0.0,
                        -1.0,
                        np.nan,
                        np.inf,
                        -np.inf,
                        float(finfo.max),
                        float(finfo.tiny),
                        float(finfo.smallest_subnormal),
                        float(dt.type(1e30)) if dt.itemsize > 2 else 6e4,  # exact in dt
                    ]
                ),
            )
        else:
            info = np.iinfo(dt)
            elements = st.one_of(
                st.integers(0, min(20000, int(info.max))),
                st.sampled_from([0, int(info.max), int(info.min), 1]),
            )
        img = draw(arrays(dt, (h, w), elements=elements))
        if fill == "zeros":
            img[...] = 0
        elif fill == "single" and img.size:
            img[...] = 0
            img[draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))] = draw(elements)
        elif fill == "constant":
            img[...] = draw(elements)
    layout = draw(st.sampled_from(["c", "fortran", "steps", "transpose", "readonly", "list"]))
    if layout == "fortran":
        img = np.asfortranarray(img)
    elif layout == "steps":
        big = np.repeat(np.repeat(img, 2, axis=0), 3, axis=1)
        img = big[::2, ::3]
    elif layout == "transpose":
        img = np.ascontiguousarray(img.T).T
    elif layout == "readonly":
        img = img.copy()
        img.setflags(write=False)
    elif layout == "list" and dtype is not object:
        return img.tolist()
    return img


@st.composite
def poses(draw):
    kind = draw(
        st.sampled_from(
            [
                "none",
                "none",
                "rigid",
                "rigid",
                "affine",
                "nan",
                "shape",
                "lastrow",
                "huge",
                "list",
                "text",
            ]
        )
    )
    if kind == "none":
        return None
    seed = draw(st.integers(0, 2**32 - 1))
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    pose[:3, 3] = draw(arrays(np.float64, 3, elements=st.floats(-1e3, 1e3)))
    if kind == "affine":
        pose[:3, :3] *= draw(st.floats(-3, 3))
    elif kind == "nan":
        pose[draw(st.integers(0, 3)), draw(st.integers(0, 3))] = draw(
            st.sampled_from([np.nan, np.inf, -np.inf])
        )
    elif kind == "shape":
        return draw(st.sampled_from([np.eye(3), np.eye(4)[:3], np.eye(5), np.ones(16), 1.0]))
    elif kind == "lastrow":
        pose[3] = [0.0, 0.0, 1.0, 1.0]
    elif kind == "huge":
        pose[:3, :3] *= 1e300
    elif kind == "list":
        return pose.tolist()
    elif kind == "text":
        return "identity"
    return pose


def as_array(depth):
    return np.asarray(depth)


def depth_problem(depth):
    """Why ``depth`` is not one depth image, or None (an independent re-statement)."""
    arr = np.asarray(depth)
    if arr.ndim != 2:
        return "shape"
    if arr.dtype.kind not in "iuf":
        return "dtype"
    if arr.size == 0:
        return "empty"
    return None


def real(v):
    """A finite real number (not a bool), as the docstrings define the parameters."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        return False
    try:
        return bool(np.isfinite(float(v)))
    except OverflowError:
        return False


def camera_problem(fx, fy, cx, cy, scale, min_depth=0.0, max_depth=None):

    for v in (fx, fy, cx, cy, scale, min_depth):
        if not real(v):
            return "value"
    if not (fx > 0 and fy > 0 and scale > 0 and min_depth >= 0):
        return "range"
    if max_depth is not None and max_depth != np.inf:
        if not real(max_depth) or not max_depth > 0 or max_depth <= min_depth:
            return "range"
    return None


def pose_problem(pose):
    if pose is None:
        return None
    try:
        arr = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        return "type"
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        return "shape"
    if not np.allclose(arr[3], [0, 0, 0, 1]):
        return "lastrow"
    return None


def reference_points(
    depth, fx, fy, cx, cy, scale, min_depth=0.0, max_depth=None, pose=None, magnitude=False
):
    """Vectorised pinhole back-projection of the valid pixels, straight from the formula."""
    values = np.asarray(depth).astype(np.float64)
    max_depth = np.inf if max_depth is None else float(max_depth)
    with np.errstate(all="ignore"):
        z = values / float(scale)
        valid = (values > 0) & np.isfinite(z) & (z > float(min_depth)) & (z <= max_depth)
        v, u = np.nonzero(valid)
        z = z[v, u]
        rays = np.stack(
            [(u - float(cx)) / float(fx), (v - float(cy)) / float(fy), np.ones(u.shape)], axis=1
        )
        if pose is None:
            points = rays * z[:, None]
        else:  # z (R ray) + t, as R (z ray) + t would overflow where R shrinks the point
            pose = np.asarray(pose, dtype=np.float64)
            rays = np.abs(rays) if magnitude else rays
            R = np.abs(pose[:3, :3]) if magnitude else pose[:3, :3]
            t = np.abs(pose[:3, 3]) if magnitude else pose[:3, 3]
            points = z[:, None] * (rays @ R.T) + t
    return points.reshape(-1, 3)


def reference_voxels(points, size):
    """np.floor + np.unique; means as sums of p / count, which cannot overflow."""
    if len(points) == 0:
        return np.empty((0, 3))
    with np.errstate(all="ignore"):
        cells = np.floor(points / size) + 0.0
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv)
    return np.stack([np.bincount(inv, points[:, j] / counts[inv]) for j in range(3)], axis=1)


def assert_close_points(out, ref, magnitude=None):
    """Equal up to 1e-9 of the magnitude of the terms (per column by default)."""
    assert out.shape == ref.shape
    if ref.size:
        if magnitude is None:
            magnitude = np.max(np.abs(ref), axis=0, keepdims=True)
        assert np.all(np.abs(out - ref) <= 1e-9 * magnitude + 1e-300), (out, ref)


def pose_magnitude(depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose):
    """Size of the terms of R p + t, for a tolerance that survives cancellation."""
    if pose is None:
        return None
    return reference_points(
        depth, fx, fy, cx, cy, scale, min_depth, max_depth, pose, magnitude=True
    )


_TILTED = np.eye(4)

_TILTED[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()

_TILTED[:3, 3] = [1.5, -2.0, 0.25]


@st.composite
def clouds(draw, n_features=3, max_n=12):
    n = draw(st.integers(0, max_n))
    kind = draw(
        st.sampled_from(["raw", "duplicates", "collinear", "mixed", "extreme", "ints", "nan"])
    )
    scale = draw(st.sampled_from([1e-9, 1e-3, 1.0, 1e3, 1e6]))
    X = draw(arrays(np.float64, (n, n_features), elements=st.floats(-1, 1))) * scale
    if kind == "duplicates" and n:
        X = np.repeat(X[: max(1, n // 3)], 3, axis=0)[:n]
    elif kind == "collinear":
        X = np.outer(X[:, 0], np.arange(1.0, n_features + 1))
    elif kind == "mixed" and n:
        X = (
            X
            * np.asarray(
                draw(arrays(np.float64, n, elements=st.sampled_from([1e-9, 1.0, 1e6, 1e12])))
            )[:, None]
        )
    elif kind == "extreme" and n:
        X.flat[draw(st.integers(0, X.size - 1))] = draw(
            st.sampled_from([1.7e308, -1.7e308, 1e300, 5e-324, 1e-310])
        )
    elif kind == "ints":
        X = np.round(X * 10).astype(draw(st.sampled_from(INT_DTYPES)))
    elif kind == "nan" and n:
        X.flat[draw(st.integers(0, X.size - 1))] = draw(st.sampled_from([np.nan, np.inf]))
    X = X + draw(st.sampled_from([0.0, 0.0, 1e4, -1e6])) if X.dtype.kind == "f" else X
    layout = draw(st.sampled_from(["c", "fortran", "steps", "readonly", "list"]))
    if layout == "fortran":
        X = np.asfortranarray(X)
    elif layout == "steps":
        X = np.repeat(X, 2, axis=0)[::2]
    elif layout == "readonly":
        X = X.copy()
        X.setflags(write=False)
    elif layout == "list":
        return X.tolist() if n else X
    return X


size_values = st.one_of(
    st.floats(1e-3, 10.0),
    st.sampled_from([1e-9, 1e6, 1e150, 1e-150]),
    special_floats,
    st.sampled_from([1, 3, None, "0.1", 10**400]),
)


def segments_bounds(X, distance):
    """(surely linked, possibly linked) matrices; a tie band of 1e-9 absorbs rounding."""
    with np.errstate(all="ignore"):
        diff = X[:, None, :] - X[None, :, :]  # inf when huge: never close
        r2 = np.sum((diff / distance) ** 2, axis=-1)
    return r2 < 1 - 1e-9, r2 < 1 + 1e-9


def components(adjacency):
    from scipy.sparse.csgraph import connected_components

    return connected_components(adjacency, directed=False)[1]


vector_entries = st.one_of(st.floats(-10, 10), special_floats)


def png_bytes(array, mode=None):
    import io

    buf = io.BytesIO()
    (Image.fromarray(array) if mode is None else Image.fromarray(array).convert(mode)).save(
        buf, format="PNG"
    )
    return buf.getvalue()


@st.composite
def png_files(draw):
    """(bytes, original 16-bit array or None): real PNGs, cut at random, or noise."""
    kind = draw(st.sampled_from(["16", "16", "8", "rgb", "rgba", "noise", "empty", "signature"]))
    if kind == "noise":
        return draw(st.binary(max_size=300)), None
    if kind == "empty":
        return b"", None
    if kind == "signature":
        return b"\x89PNG\r\n\x1a\n" + draw(st.binary(max_size=200)), None
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    values = np.random.default_rng(seed).integers(0, 65536, size=(h, w))
    if kind == "16":
        array = values.astype(np.uint16)
        data = png_bytes(array)
    elif kind == "8":
        array, data = None, png_bytes((values % 256).astype(np.uint8))
    else:
        array = None
        data = png_bytes((values % 256).astype(np.uint8), "RGB" if kind == "rgb" else "RGBA")
    cut = draw(st.one_of(st.just(len(data)), st.integers(0, len(data))))
    return data[:cut], (array if cut == len(data) else ("cut", array))


LINE_KINDS = [
    "ok",
    "ok",
    "ok",
    "comment",
    "blank",
    "absent",
    "no_name",
    "bad_ts",
    "nan_ts",
    "garbage",
]

GT_KINDS = ["none", "ok", "ok", "short", "nan", "zero_q", "text", "empty", "binary"]


@st.composite
def tum_folders(draw):
    lines = draw(st.lists(st.sampled_from(LINE_KINDS), max_size=6))
    listing = draw(st.sampled_from(["listing", "listing", "names", "binary"]))
    images = draw(
        st.lists(
            st.sampled_from(["16", "16", "16", "8", "cut"]),
            min_size=len(lines),
            max_size=len(lines),
        )
    )
    gt = draw(st.sampled_from(GT_KINDS))
    max_frames = draw(st.sampled_from([None, None, 1, 2, 0, -1, 1.5, True]))
    vanish = draw(st.booleans())
    return lines, listing, images, gt, max_frames, vanish


def _write_folder(root, lines, listing, images, gt):
    """Write the folder; the expected (timestamp, array, image kind) of the usable lines."""
    (root / "depth").mkdir(parents=True)
    text = ["# depth maps"]
    expected, bad_line = [], None
    rng = np.random.default_rng(len(lines))
    for i, (kind, image) in enumerate(zip(lines, images)):
        t = f"{1.0 + i * 0.5:.6f}"
        name = f"depth/{t}.png"
        array = rng.integers(0, 65536, size=(3, 4)).astype(np.uint16)
        if kind in ("ok", "absent", "no_name", "bad_ts", "nan_ts", "garbage") and kind != "absent":
            data = png_bytes(array) if image != "8" else png_bytes((array % 256).astype(np.uint8))
            if image == "cut":
                data = data[: len(data) // 2]
            (root / name).write_bytes(data)
        line = {
            "ok": f"{t} {name}",
            "comment": "# a comment",
            "blank": "   ",
            "absent": f"{t} {name}",
            "no_name": t,
            "bad_ts": f"t{t} {name}",
            "nan_ts": f"nan {name}",
            "garbage": "\x07 !? ",
        }[kind]
        text.append(line)
        if kind in ("no_name", "bad_ts", "nan_ts", "garbage") and bad_line is None:
            bad_line = len(text)
        if kind == "ok":
            expected.append((float(t), array, image))
    if listing == "listing":
        (root / "depth.txt").write_text("\n".join(text) + "\n")
    elif listing == "binary":
        (root / "depth.txt").write_bytes(b"\xff\xfe\x00bad")
    gt_text = {
        "ok": "# gt\n1.0 1 2 3 0 0 0 1\n2.0 1 2 3 0.1 0.2 0.3 0.9\n",
        "short": "1.0 2.0 3.0\n",
        "nan": "1.0 nan 0 0 0 0 0 1\n",
        "zero_q": "1.0 0 0 0 0 0 0 0\n",
        "text": "one two three four five six seven eight\n",
        "empty": "# nothing\n",
        "binary": None,
    }.get(gt)
    if gt == "binary":
        (root / "groundtruth.txt").write_bytes(b"\xff\xfe\x00\x01")
    elif gt_text is not None:
        (root / "groundtruth.txt").write_text(gt_text)
    return expected, bad_line


def tum_outcome(lines, listing, images, gt, max_frames, vanish):
    """What read_tum_folder must do, from the folder's spec: (error type, words) or None."""
    if not (
        isinstance(max_frames, int)
        and not isinstance(max_frames, bool)
        and max_frames >= 1
        or max_frames is None
    ):
        return ValueError, "max_frames"
    if listing == "binary":
        return ValueError, "depth.txt: not a UTF-8"
    written = [(k, im) for k, im in zip(lines, images) if k not in ("absent", "comment", "blank")]
    if listing == "listing":
        text_lines = ["# depth maps"] + list(lines)
        for number, kind in enumerate(text_lines[1:], start=2):
            if kind in ("no_name", "bad_ts", "nan_ts", "garbage"):
                return ValueError, f"depth.txt:{number}:"
        entries = [k for k in lines if k in ("ok", "absent")]
        if not entries:
            return FileNotFoundError, "No depth frames"
        usable = [im for k, im in zip(lines, images) if k == "ok"]
        if not usable:
            return FileNotFoundError, "None of the"
    else:
        usable = [im for _, im in written]
        if not usable:
            return FileNotFoundError, "No depth frames"
    usable = usable[:max_frames]
    if gt not in ("none", "ok"):
        return ValueError, "groundtruth.txt"
    if vanish:
        return FileNotFoundError, "vanished"
    if any(im != "16" for im in usable):
        return ValueError, ".png"
    return None


def is_rotation(R):
    with np.errstate(all="ignore"):  # huge entries: R^T R overflows, and is no rotation
        return bool(np.allclose(R.T @ R, np.eye(3)))
