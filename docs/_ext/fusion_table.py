"""Tables of the fusion benchmark, from the JSON of ``benchmarks/bench_fusion.py``.

As a Sphinx extension (listed in ``docs/conf.py``) it adds the directive::

    .. fusion-results:: ../benchmarks/results/fusion.json

which reads the file when the page is built and inserts the accuracy table of every
data set, the cost of ``add``, the bytes of map deltas and the rendering errors; a note
instead when the file is absent. As a script it prints the same reStructuredText::

    python docs/_ext/fusion_table.py [benchmarks/results/fusion.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from perf_table import _list_table, add_results_directive

REGENERATE = "python benchmarks/bench_fusion.py -o benchmarks/results/fusion.json"
_NAMES = {
    "tum_fr1_xyz": "TUM fr1/xyz (real Kinect frames, ground-truth poses)",
    "icl_nuim": "ICL-NUIM living room (rendered)",
    "redwood": "Redwood living room 1 (rendered, Kinect noise)",
    "synthetic_room_100": "synthetic room, one lap of the camera path, then the same poses again",
}


def _accuracy(key, data):
    rows = []
    for r in data["rows"]:
        growth = r.get("second_half_growth")
        rows.append(
            [
                r["method"],
                f"{r['components']:.0f}",
                f"{r['R']:.3f}",
                f"{r['ll']:.2f}",
                "--" if growth is None else f"{growth:+.0%}",
                "--" if "R_shuffled" not in r else f"{r['R_shuffled']:.3f}",
                "--" if "ms_per_add" not in r else f"{r['ms_per_add']:.1f}",
                "--"
                if "cells" not in r
                else f"{r['cells']['point_only']} / {r['cells']['model_only']:.0f}",
            ]
        )
    title = f"{_NAMES.get(key, key)}: {data['n_frames']} frames, {data['n_points']} world points"
    if data.get("surface_growth") is not None:
        title += (
            f"; the surface itself (0.1 m cells of the world points) grows "
            f"{data['surface_growth']:+.0%} over the second half of the frames"
        )
    return _list_table(
        title,
        [
            "map",
            "components",
            "R",
            "mean log-likelihood (nats/point)",
            "growth over the second half of the frames",
            "R, frames shuffled",
            "ms per add",
            "cells with points outside the model / model cells without points",
        ],
        rows,
    )


def _pseudo(key, data):
    rows = [
        [
            r["method"].removeprefix("tried: refit on pseudo voxel means "),
            r["pseudo_points"],
            f"{r['cells_found']:.0%}",
            f"{r['cells_real']:.0%}",
            f"{r['median_error_mm']:.0f} / {r['p90_error_mm']:.0f}",
        ]
        for r in data["rows"]
        if "median_error_mm" in r
    ]
    if not rows:
        return []
    return _list_table(
        f"{_NAMES.get(key, key)}: pseudo voxel means against the {data['n_points']} real ones",
        [
            "pseudo voxel means (samples, least mass of a cell)",
            "cells",
            "real cells found",
            "pseudo cells that are real",
            "distance to the real voxel mean, median / 90th percentile (mm)",
        ],
        rows,
    )


def _held_out(key, data):
    splits = data.get("held_out")
    if not splits:
        return []
    names = list(splits)
    labels = [r["method"] for r in splits[names[0]]["rows"]]
    rows = []
    for i, label in enumerate(labels):
        row = [label]
        for split in names:
            r = splits[split]["rows"][i]
            row.append(f"{r['components']} / {r['R']:.3f} / {r['ll']:.2f}")
        rows.append(row)
    return _list_table(
        f"{_NAMES.get(key, key)}, held out: models of half of the frames scored on the "
        "other half's world points ("
        + ", ".join(f"{s}: {splits[s]['n_points']} points" for s in names)
        + ")",
        ["model"] + [f"{s}: components / R / log-likelihood" for s in names],
        rows,
    )


def results_to_rst(res):
    lines = [
        f"Measured on {res.get('cpu', 'an unknown CPU')} (one thread; the machine was "
        f"shared), with ``{res.get('command', REGENERATE)}``.",
        "",
    ]
    for key, data in res.get("datasets", {}).items():
        lines += _accuracy(key, data)
    for key, data in res.get("datasets", {}).items():
        lines += _pseudo(key, data)
    for key, data in res.get("datasets", {}).items():
        lines += _held_out(key, data)
    add = res.get("add_time")
    if add:
        lines += _list_table(
            f"Time of one add ({add['dataset']}, a frame of {add['nearest']['frame_components']}"
            " components, best of the repeats)",
            ["merge rule", "map components", "best ms", "median ms"],
            [
                [
                    m,
                    add[m]["map_components"],
                    f"{add[m]['best_ms']:.2f}",
                    f"{add[m]['median_ms']:.2f}",
                ]
                for m in ("criterion", "nearest")
            ],
        )
    d = res.get("deltas")
    if d:
        rows = [
            [f"full map each frame (float32), {m}", f"{d[m]['full_map_float32']:.0f}"]
            for m in ("criterion", "nearest")
        ]
        rows += [
            [
                f"delta since the previous frame, {m} (float64, exact)",
                f"{d[m]['delta']:.0f} (first {d[m]['delta_first']}, then {d[m]['delta_rest']:.0f})",
            ]
            for m in ("criterion", "nearest")
        ]
        rows += [
            ["the frame's own model, float32", f"{d['frame_model_float32']:.0f}"],
            ["the frame's own model, float16", f"{d['frame_model_float16']:.0f}"],
        ]
        lines += _list_table(
            f"Bytes sent per frame over the {d['n_frames']} TUM frames",
            ["what is sent", "bytes per frame"],
            rows,
        )
    r = res.get("render")
    if r:
        lines += _list_table(
            f"Rendering at each TUM frame's pose against its depth image ({r['n_frames']} "
            "frames, pixels valid in both)",
            ["model rendered", "MAE (m)", "RMSE (m)", "empty", "overfilled"],
            [
                [
                    k,
                    f"{v['mae_m']:.4f}",
                    f"{v['rmse_m']:.4f}",
                    f"{v['empty']:.1%}",
                    f"{v['overfilled']:.1%}",
                ]
                for k, v in r["rows"].items()
            ],
        )
    return lines


def render(path, shown_path=None):
    path = Path(path)
    if not path.is_file():
        return [
            f".. note:: No fusion results at ``{shown_path or path}`` yet; run ``{REGENERATE}``.",
            "",
        ]
    try:
        return results_to_rst(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError, KeyError) as exc:
        return [
            f".. note:: ``{shown_path or path}`` could not be read: {str(exc).replace('`', '')}",
            "",
        ]


def setup(app):
    return add_results_directive(app, "fusion-results", render)


if __name__ == "__main__":
    target = (
        sys.argv[1]
        if len(sys.argv) > 1
        else str(Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "fusion.json")
    )
    print("\n".join(render(target)))
