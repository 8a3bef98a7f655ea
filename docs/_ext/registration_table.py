"""Tables of ``benchmarks/bench_registration.py``'s JSON, for docs/registration.rst.

As a Sphinx extension (listed in ``docs/conf.py``) it adds the directive::

    .. registration-results:: ../benchmarks/results/registration.json

which inserts the tables when the page is built (a note when the file is absent). As
a script it prints the same reStructuredText::

    python docs/_ext/registration_table.py [benchmarks/results/registration.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from perf_table import _list_table, add_results_directive

REGENERATE = "python benchmarks/bench_registration.py --json benchmarks/results/registration.json"


def _f(value, fmt):
    return "--" if value is None else format(value, fmt)


def render(path):
    path = Path(path)
    if not path.is_file():
        return [
            ".. note::",
            "",
            f"   No registration results at ``{path.name}``; run ``{REGENERATE}``.",
            "",
        ]
    res = json.loads(path.read_text())
    m = res.get("machine", {})
    load = m.get("loadavg_start")
    where = m.get("note") or (f"load average {load[0]:.2f} at the start" if load else "")
    later = m.get("loadavg_maps")  # 1-minute loads when the map rows were re-measured
    if later:
        where += f"; the odometry and two-map rows later, at load {max(later):.2f}"
    lines = [
        f"Measured on {m.get('cpu', 'unknown CPU')}, one thread, Python "
        f"{m.get('python', '?')}; {where}. Regenerate with ``{REGENERATE}``.",
        "",
    ]
    for gap in (1, 5):
        rows = []
        for r in res["pairs"]:
            if r["gap"] != gap:
                continue
            rows.append(
                [
                    r["method"],
                    _f(r["voxel"], "g"),
                    f"{r['t_median_cm']:.2f} / {r['t_p90_cm']:.2f} / {r['t_max_cm']:.2f}",
                    f"{r['r_median_deg']:.2f} / {r['r_p90_deg']:.2f} / {r['r_max_deg']:.2f}",
                    "--"
                    if r.get("t_median_cm_interp") is None
                    else f"{r['t_median_cm_interp']:.2f} / {r['t_p90_cm_interp']:.2f} / "
                    f"{r['t_max_cm_interp']:.2f}",
                    _f(r.get("ms_median"), ".3f")
                    + ("" if r.get("ms_max") is None else f" / {r['ms_max']:.3f}"),
                    _f(r.get("time_ratio_to_register"), ".2f"),
                ]
            )
        n = 29 if gap == 1 else 25
        lines += _list_table(
            f"TUM fr1/xyz, {n} pairs {gap} frame{'s' if gap > 1 else ''} apart, from the identity",
            [
                "method",
                "voxel (m)",
                "translation error cm (median / 90 % / max)",
                "rotation error deg (median / 90 % / max)",
                "translation error cm against the interpolated truth (median / 90 % / max)",
                "ms (median / max)",
                "time / register's",
            ],
            rows,
        )
    odo = res.get("odometry", {})
    lines += _list_table(
        "Odometry over the 30 frames (track)",
        ["mode", "ATE cm", "ATE cm, interpolated truth", "seconds (30 frames)", "not converged"],
        [
            [
                k,
                f"{v['ate_cm']:.2f}",
                _f(v.get("ate_cm_interp"), ".2f"),
                f"{v['seconds']:.2f}",
                str(v["unconverged"]),
            ]
            for k, v in odo.items()
        ],
    )
    rows = []
    for key, name in (
        ("two_maps_tum", "TUM fr1/xyz, frames 0-14 vs 15-29"),
        ("two_maps_synthetic", "synthetic room, frames 0-14 vs 15-29"),
    ):
        v = res.get(key)
        if v:
            rows.append(
                [
                    name,
                    f"{v['n_components'][0]} / {v['n_components'][1]}",
                    f"{v['recovered']} of {v['trials']}",
                    f"{v['t_median_cm']:.2f} / {v['r_median_deg']:.2f}",
                    f"{v['seconds_median']:.3f} / {v['seconds_max']:.3f}",
                ]
            )
    lines += _list_table(
        "Two maps without a guess (register(..., global_search=True))",
        [
            "maps",
            "components",
            "within 5 cm / 2 deg",
            "median error cm / deg",
            "seconds (median / max)",
        ],
        rows,
    )
    return lines


def setup(app):
    return add_results_directive(app, "registration-results", lambda path, shown: render(path))


if __name__ == "__main__":
    target = (
        sys.argv[1]
        if len(sys.argv) > 1
        else str(
            Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "registration.json"
        )
    )
    print("\n".join(render(target)))
