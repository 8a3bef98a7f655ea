"""Tables of docs/exchange.rst, from the JSON of ``benchmarks/bench_exchange.py``.

As a Sphinx extension (listed in ``docs/conf.py``) it adds the directive::

    .. exchange-results:: ../benchmarks/results/exchange.json
       :table: wire

with ``:table:`` one of ``wire`` (size and accuracy per wire precision) and ``render``
(``render_depth`` against the original depth images). It reads the file when the page
is built (the path is relative to the page); when the file is absent or cannot be read
it inserts a note instead, so the documentation always builds.

As a script it prints the reStructuredText of both::

    python docs/_ext/exchange_tables.py [benchmarks/results/exchange.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from perf_table import _fixed, _list_table, _number

REGENERATE = "python benchmarks/bench_exchange.py"
TABLES = ("wire", "render")


def _count(value):
    """A whole number with thousands separators, or "--"."""
    try:
        return f"{round(float(value)):,}"
    except (TypeError, ValueError, OverflowError):
        return "--"


def _signed(value, decimals=4):
    """``value`` to ``decimals`` places, without a minus sign on a rounded zero."""
    try:
        return _fixed(round(float(value), decimals) + 0.0, decimals)
    except (TypeError, ValueError, OverflowError):
        return "--"


def _machine(results):
    m = results.get("machine") or {}
    parts = [m[k] for k in ("cpu",) if m.get(k)]
    parts += [
        f"{name} {m[k]}"
        for name, k in (("numpy", "numpy"), ("numba", "numba"), ("sklearn-ihgmm", "sklearn_ihgmm"))
        if m.get(k)
    ]
    if m.get("date"):
        parts.append(f"measured {str(m['date'])[:10]}")
    if (results.get("settings") or {}).get("quick"):
        parts.append("``--quick`` run (few frames)")
    return [f"*Measured with* ``{REGENERATE}``: " + "; ".join(parts) + ".", ""] if parts else []


def _caption(data):
    facts = [
        f"{data['n_frames']} frames" if data.get("n_frames") else None,
        f"{_fixed(data.get('components_mean'), 1)} components"
        if data.get("components_mean")
        else None,
        f"{_number(data.get('points_mean'), 3)} points a frame"
        if data.get("points_mean")
        else None,
    ]
    facts = [f for f in facts if f]
    return (data.get("title") or "") + (" (" + ", ".join(facts) + ")" if facts else "")


def wire_table(results):
    rows = []
    for data in (results.get("wire") or {}).values():
        first = True
        for name, r in (data.get("rows") or {}).items():
            rows.append(
                [
                    _caption(data) if first else "\\",
                    name,
                    _count(r.get("bytes_mean")),
                    _fixed(r.get("R_mean"), 4),
                    _fixed(r.get("H_mean"), 4),
                    _signed(r.get("H_max_loss")) if name != "fitted" else "--",
                ]
            )
            first = False
    if not rows:
        return ["No wire-format results in the file.", ""]
    header = ["data", "precision", "bytes/model", "R", "H", "largest H loss of a frame"]
    return _list_table("", header, rows, widths=[34, 12, 12, 10, 10, 16])


def render_table(results):
    rows = []
    for data in (results.get("render") or {}).values():
        first = True
        for r in (data.get("rows") or {}).values():
            rows.append(
                [
                    _caption(data) if first else "\\",
                    r.get("method", "--"),
                    f"{r.get('n_sigma', 0):g}",
                    _fixed(r.get("MAE"), 4),
                    _fixed(r.get("RMSE"), 4),
                    _fixed(100 * r["empty"], 1) + " %" if "empty" in r else "--",
                    _fixed(100 * r["overfilled"], 1) + " %" if "overfilled" in r else "--",
                ]
            )
            first = False
    if not rows:
        return ["No rendering results in the file.", ""]
    # (the JSON also has the render time of each row; speed is measured as ratios in
    # benchmarks/run_benchmarks.py, not tabled here from one loaded machine)
    header = [
        "data",
        "method",
        "n_sigma",
        "MAE (m)",
        "RMSE (m)",
        "valid pixels left empty",
        "filled, original 0",
    ]
    return _list_table("", header, rows, widths=[30, 8, 8, 10, 10, 14, 14])


def missing_note(path, reason="no results yet"):
    return [
        ".. note::",
        "",
        f"   **No measured table yet** ({reason}): ``{path}`` is not there to read.",
        f"   Produce it with ``{REGENERATE}`` and build the documentation again.",
        "",
    ]


def render(path, table, shown_path=None):
    """reStructuredText lines of one table of the file at ``path``, or a note."""
    if table not in TABLES:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    path = Path(path)
    shown = shown_path or str(path)
    if not path.is_file():
        return missing_note(shown)
    try:
        results = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(results, dict):
            raise ValueError("the JSON must hold an object at the top level")
        body = {"wire": wire_table, "render": render_table}[table]
        return body(results) + _machine(results)
    except (OSError, ValueError, TypeError, AttributeError, KeyError) as exc:
        return missing_note(shown, f"the file could not be read: {exc}".replace("`", "'"))


def setup(app):
    from docutils import nodes
    from docutils.parsers.rst import directives
    from docutils.statemachine import StringList
    from sphinx.util.docutils import SphinxDirective
    from sphinx.util.nodes import nested_parse_with_titles

    class ExchangeResults(SphinxDirective):
        """``.. exchange-results:: PATH`` with ``:table: wire|render``."""

        required_arguments = 1
        option_spec = {
            "table": lambda arg: directives.choice(arg, TABLES),
            "shown-path": directives.unchanged,
        }

        def run(self):
            _, path = self.env.relfn2path(self.arguments[0], self.env.docname)
            self.env.note_dependency(path)  # rebuild the page when the results change
            lines = render(
                path,
                self.options.get("table", "wire"),
                self.options.get("shown-path", self.arguments[0]),
            )
            container = nodes.container()
            nested_parse_with_titles(self.state, StringList(lines, source=str(path)), container)
            return container.children

    app.add_directive("exchange-results", ExchangeResults)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    target = (
        sys.argv[1]
        if len(sys.argv) > 1
        else str(Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "exchange.json")
    )
    for name in TABLES:
        print("\n".join(render(target, name)))
