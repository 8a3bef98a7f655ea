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

REGENERATE = "python benchmarks/bench_registration.py --json benchmarks/results/registration.json"


def _f(value, fmt):
    return "--" if value is None else format(value, fmt)


def _table(title, header, rows):
    lines = [f".. list-table:: {title}", "   :header-rows: 1", ""]
    for row in [header] + rows:
        lines.append(f"   * - {row[0]}")
        lines.extend(f"     - {c}" for c in row[1:])
    return lines + [""]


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
    lines = [
        f"Measured on {m.get('cpu', 'unknown CPU')}, one thread, Python "
        f"{m.get('python', '?')}; {m.get('note', '')}. Regenerate with ``{REGENERATE}``.",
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
                    _f(r.get("ms_median"), ".3f"),
                    _f(r.get("time_ratio_to_register"), ".2f"),
                ]
            )
        n = 29 if gap == 1 else 25
        lines += _table(
            f"TUM fr1/xyz, {n} pairs {gap} frame{'s' if gap > 1 else ''} apart, from the identity",
            [
                "method",
                "voxel (m)",
                "translation error cm (median / 90 % / max)",
                "rotation error deg (median / 90 % / max)",
                "ms (median)",
                "time / register's",
            ],
            rows,
        )
    odo = res.get("odometry", {})
    lines += _table(
        "Odometry over the 30 frames (track)",
        ["mode", "ATE cm", "seconds (30 frames)", "not converged"],
        [
            [k, f"{v['ate_cm']:.2f}", f"{v['seconds']:.2f}", str(v["unconverged"])]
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
    lines += _table(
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
    from docutils import nodes
    from docutils.statemachine import StringList
    from sphinx.util.docutils import SphinxDirective
    from sphinx.util.nodes import nested_parse_with_titles

    class RegistrationResults(SphinxDirective):
        required_arguments = 1

        def run(self):
            _, path = self.env.relfn2path(self.arguments[0], self.env.docname)
            self.env.note_dependency(path)
            container = nodes.container()
            nested_parse_with_titles(
                self.state, StringList(render(path), source=str(path)), container
            )
            return container.children

    app.add_directive("registration-results", RegistrationResults)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    target = (
        sys.argv[1]
        if len(sys.argv) > 1
        else str(
            Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "registration.json"
        )
    )
    print("\n".join(render(target)))
