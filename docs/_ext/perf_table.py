"""Tables of the benchmark results, from the JSON of ``benchmarks/run_benchmarks.py``.

As a Sphinx extension (listed in ``docs/conf.py``) it adds the directive::

    .. benchmark-results:: ../benchmarks/results/reference.json

which reads the file when the page is built (the path is relative to the page) and
inserts one table per data set, the speed-of-light tables and one of the start-up
costs (``:sections: speed-of-light``: the machine and the speed-of-light tables only).
When the file is absent or cannot be read, it inserts a note saying so instead, so the
documentation always builds. The page is rebuilt whenever the file changes.

As a script it prints the same reStructuredText::

    python docs/_ext/perf_table.py [benchmarks/results/reference.json]
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

REGENERATE = "python benchmarks/run_benchmarks.py --json benchmarks/results/reference.json"

# rows of each data-set table: (heading, key in the method's record, formatter)
_PERCENT = "percent"


def _finite(value):
    """``value`` as a finite float, or None when it is missing, not a number or not finite."""
    if value is None or isinstance(value, bool):
        return None
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _number(value, digits=3):
    """``value`` with ``digits`` significant digits, or "--" when it is missing."""
    value = _finite(value)
    if value is None:
        return "--"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(digits - 1 - magnitude, 0)
    return f"{value:,.{decimals}f}"


def _fixed(value, decimals):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "--"
    return f"{value:.{decimals}f}" if math.isfinite(value) else "--"


def _cell(text):
    """A list-table cell: one line, no stray markup."""
    text = " ".join(str(text).split())
    return text.replace("|", "/") or "--"


def _list_table(title, header, rows, widths=None):
    lines = [f".. list-table:: {title}" if title else ".. list-table::", "   :header-rows: 1"]
    if widths:
        lines.append("   :widths: " + " ".join(str(w) for w in widths))
    lines.append("")
    for row in [header] + rows:
        lines.append(f"   * - {_cell(row[0])}")
        lines.extend(f"     - {_cell(c)}" for c in row[1:])
    lines.append("")
    return lines


def _machine(results):
    m = results.get("machine") or {}
    s = results.get("settings") or {}
    git = m.get("git") or {}
    parts = []
    if m.get("cpu"):
        cores = m.get("cores_available", m.get("cores"))
        parts.append(f"{m['cpu']}" + (f", {cores} cores" if cores else ""))
    versions = [
        f"{name} {m[key]}"
        for name, key in (
            ("Python", "python"),
            ("numpy", "numpy"),
            ("scipy", "scipy"),
            ("numba", "numba"),
            ("scikit-learn", "sklearn"),
            ("sklearn-ihgmm", "sklearn_ihgmm"),
        )
        if m.get(key)
    ]
    if versions:
        parts.append(", ".join(versions))
    if git.get("repo_head"):
        parts.append(
            f"git {str(git['repo_head'])[:10]}"
            + (" with local changes" if git.get("package_modified") else "")
        )
    if m.get("date"):
        parts.append(f"measured {str(m['date'])[:10]}")
    run = []
    if s.get("mode"):
        run.append(f"``{s['mode']}`` run")
    if s.get("repeats"):
        run.append(f"IH-GMM timed best of {s['repeats']} per frame")
    if s.get("voxel_size"):
        run.append(f"{s['voxel_size']:g} m voxel filter")
    if run:
        parts.append(", ".join(run))
    lines = []
    if parts:
        lines += ["**Machine and run.** " + "; ".join(parts) + ".", ""]
    if m.get("label"):
        lines += [f"**Label of the run.** {' '.join(str(m['label']).split())}", ""]
    return lines


def _dataset_table(key, data):
    methods = data.get("methods") or {}
    title = data.get("title") or key
    n_frames = data.get("n_frames")
    points = data.get("points_median")
    caption = title
    facts = []
    if n_frames is not None:
        facts.append(f"{n_frames} frame{'s' if n_frames != 1 else ''}")
    if points is not None:
        facts.append(f"median {_number(points, 4)} filtered points")
    if facts:
        caption += " (" + ", ".join(facts) + ")"
    header = ["method", "ms/frame (median)", "min-max", "K", "R", "coverage", "bytes %", "x ours"]
    rows = []
    for name, rec in methods.items():
        rec = rec or {}
        rows.append(
            [
                name,
                _number(rec.get("ms_median")),
                f"{_number(rec.get('ms_min'))}-{_number(rec.get('ms_max'))}",
                _fixed(rec.get("components_mean"), 1),
                _fixed(rec.get("R_mean"), 3),
                _fixed(rec.get("coverage_mean"), 3),
                _fixed(100 * rec["compression_mean"], 1)
                if isinstance(rec.get("compression_mean"), (int, float))
                else "--",
                _number(rec.get("ratio_to_ours_median")),
            ]
        )
    lines = [f".. rubric:: {caption}", ""]
    if not rows:
        return lines + ["No method was measured on this data set.", ""]
    lines += _list_table("", header, rows, widths=[26, 12, 14, 7, 7, 8, 8, 8])
    notes = [data.get("note")] + [
        f"{n}: {r.get('note')}" for n, r in methods.items() if isinstance(r, dict) and r.get("note")
    ]
    notes = [" ".join(str(n).split()) for n in notes if n]
    if notes:
        lines += ["*Note:* " + "; ".join(notes) + ".", ""]
    return lines


_SOL_WHAT = {
    "plain voxel kernel": "the least work of the pretreatment: one pass, a hash of voxel sums",
    "transform": "DepthMapTransformer.transform",
    "transform + fit": "depth image to mixture, as a user calls it",
    "pipeline fit": "make_pipeline(DepthMapTransformer(...), IHGaussianMixture()).fit",
    "no-op pipeline": "scikit-learn's own Pipeline.fit of two no-op steps",
    "transform + fit, skip validation": "the same, skip_parameter_validation=True",
    "pipeline fit, skip validation": "the Pipeline, skipping parameter validation likewise",
    "no-op pipeline, skip validation": "scikit-learn's own floor, skipping parameter validation",
    "fit": "IHGaussianMixture().fit of the filtered points",
    "EM sweep": "the least work of an EM step: one E+M step, 2 components, all points",
    "2-means sweep": "one 2-means assignment and update over all points",
}


def _speed_of_light(key, data):
    """The product's stages against the least work, for one depth-image data set."""
    sol = data.get("speed_of_light")
    if not isinstance(sol, dict) or not isinstance(sol.get("ms_median"), dict):
        return []
    med, ratios = sol["ms_median"], sol.get("ratios_median") or {}
    rows = [[name, _number(ms), _SOL_WHAT.get(name, "")] for name, ms in med.items()]
    lines = [f".. rubric:: Speed of light: {data.get('title') or key}", ""]
    lines += _list_table("", ["stage", "ms/frame (median)", "what"], rows, widths=[20, 12, 60])
    said = []
    if "transform / plain voxel kernel" in ratios:
        plain = _fixed(ratios["transform / plain voxel kernel"], 2)
        said.append(f"transform / plain voxel kernel {plain}")
    if "pipeline fit - (transform + fit), ms" in ratios:
        said.append(
            "Pipeline fit - (transform + fit) "
            f"{_fixed(ratios['pipeline fit - (transform + fit), ms'], 3)} ms"
        )
    if "pipeline fit - (transform + fit) - no-op pipeline, ms" in ratios:
        rest = _fixed(ratios["pipeline fit - (transform + fit) - no-op pipeline, ms"], 3)
        said.append(f"beyond scikit-learn's no-op Pipeline {rest} ms")
    if "pipeline fit - (transform + fit), skip validation, ms" in ratios:
        skip = _fixed(ratios["pipeline fit - (transform + fit), skip validation, ms"], 3)
        said.append(f"skipping parameter validation {skip} ms")
    if "fit / EM sweep" in ratios:
        said.append(f"fit = {_fixed(ratios['fit / EM sweep'], 0)} EM sweeps")
    hem = data.get("hem_over_e2e_median")
    if hem is not None:
        said.append(f"H-EM-GMM / IH-GMM E e2e {_fixed(hem, 0)}x")
    if said:
        lines += ["Per frame, then the median over frames: " + "; ".join(said) + ".", ""]
    return lines


def _summary(datasets):
    header = [
        "data set",
        "frames",
        "points",
        "IH-GMM E end to end (ms)",
        "fit (ms)",
        "K",
        "R",
        "bytes %",
    ]
    rows = []
    for key, data in datasets.items():
        methods = data.get("methods") or {}
        e2e = methods.get("IH-GMM E e2e") or {}
        fit = methods.get("IH-GMM E fit") or {}
        rec = fit or e2e
        rows.append(
            [
                data.get("title") or key,
                data.get("n_frames", "--"),
                _number(data.get("points_median"), 4),
                _number(e2e.get("ms_median")),
                _number(fit.get("ms_median")),
                _fixed(rec.get("components_mean"), 1),
                _fixed(rec.get("R_mean"), 3),
                _fixed(100 * rec["compression_mean"], 1)
                if isinstance(rec.get("compression_mean"), (int, float))
                else "--",
            ]
        )
    if not rows:
        return []
    return _list_table(
        "IHGaussianMixture() on every data set", header, rows, widths=[30, 8, 8, 14, 10, 7, 7, 8]
    )


def _startup(startup):
    if not startup:
        return []
    rows = []
    imp = startup.get("import_ms") or {}
    if imp:
        rows.append(
            [
                "``import sklearn_ihgmm``",
                f"{_number(imp.get('median'))} ms",
                f"median of {imp.get('n', '?')} fresh processes",
            ]
        )
    warm = startup.get("first_fit_warm_cache_ms") or {}
    if warm:
        rows.append(
            [
                "first end-to-end fit, warm numba cache",
                f"{_number(warm.get('median'))} ms",
                f"then {_number(warm.get('second_fit_median'))} ms for the second",
            ]
        )
    cold = startup.get("first_fit_cold_cache_ms") or {}
    if cold:
        rows.append(
            [
                "first end-to-end fit, cold numba cache (compiles every kernel)",
                f"{_number(cold.get('value'))} ms",
                "one run",
            ]
        )
    mem = startup.get("peak_memory_MiB") or {}
    if mem:
        rows.append(
            [
                "peak extra memory of one frame end to end",
                f"{_number(mem.get('vmhwm_delta_median', mem.get('ru_maxrss_delta_median')))} MiB",
                f"tracemalloc peak {_number(mem.get('tracemalloc_peak'))} MiB",
            ]
        )
    if not rows:
        return []
    frame = startup.get("frame")
    title = "Start-up costs" + (f" ({frame})" if frame else "")
    return _list_table(title, ["what", "cost", "detail"], rows, widths=[45, 15, 40])


def missing_note(path, reason="no benchmark results yet"):
    """reStructuredText of the note shown instead of the tables."""
    return [
        ".. note::",
        "",
        f"   **No benchmark results yet** ({reason}): ``{path}`` is not there to read.",
        "   Produce it with",
        "",
        "   .. code-block:: bash",
        "",
        f"      {REGENERATE}",
        "",
        "   and build the documentation again.",
        "",
    ]


SECTIONS = ("all", "speed-of-light")


def results_to_rst(results, sections="all"):
    """reStructuredText lines of the tables of one benchmark JSON (a dict); ``sections``
    "speed-of-light" keeps the machine line and the speed-of-light tables only."""
    if not isinstance(results, dict):
        raise ValueError("the benchmark JSON must hold an object at the top level")
    datasets = results.get("datasets") or {}
    lines = _machine(results)
    if sections == "all":
        lines += _summary(datasets)
        for key, data in datasets.items():
            lines += _dataset_table(key, data or {})
    for key, data in datasets.items():
        lines += _speed_of_light(key, data or {})
    if sections == "all":
        lines += _startup(results.get("startup"))
    return lines


def render(path, shown_path=None, sections="all"):
    """reStructuredText lines for the file at ``path``: tables, or a note."""
    path = Path(path)
    shown = shown_path or str(path)
    if not path.is_file():
        return missing_note(shown)
    try:
        results = json.loads(path.read_text(encoding="utf-8"))
        return results_to_rst(results, sections)
    except (OSError, ValueError, TypeError, AttributeError, KeyError) as exc:
        return missing_note(shown, f"the file could not be read: {exc}".replace("`", "'"))


# ----------------------------------------------------------------- Sphinx
def add_results_directive(app, name, render):
    """Register ``.. NAME:: PATH``: the lines ``render(path, PATH)`` parsed in place.

    ``path`` is PATH relative to the page; the page is rebuilt when the file changes.
    """
    from docutils import nodes
    from docutils.statemachine import StringList
    from sphinx.util.docutils import SphinxDirective
    from sphinx.util.nodes import nested_parse_with_titles

    class ResultsDirective(SphinxDirective):
        required_arguments = 1

        def run(self):
            _, path = self.env.relfn2path(self.arguments[0], self.env.docname)
            self.env.note_dependency(path)
            lines = render(path, self.arguments[0])
            container = nodes.container()
            nested_parse_with_titles(self.state, StringList(lines, source=str(path)), container)
            return container.children

    app.add_directive(name, ResultsDirective)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}


def setup(app):
    from docutils import nodes
    from docutils.parsers.rst import directives
    from docutils.statemachine import StringList
    from sphinx.util import logging
    from sphinx.util.docutils import SphinxDirective
    from sphinx.util.nodes import nested_parse_with_titles

    logger = logging.getLogger(__name__)

    class BenchmarkResults(SphinxDirective):
        """``.. benchmark-results:: PATH`` (relative to the page, or /-rooted at srcdir)."""

        required_arguments = 1
        has_content = False
        option_spec = {
            "shown-path": directives.unchanged,
            "sections": lambda arg: directives.choice(arg, SECTIONS),
        }

        def run(self):
            rel, path = self.env.relfn2path(self.arguments[0], self.env.docname)
            self.env.note_dependency(path)  # rebuild the page when the results change
            shown = self.options.get("shown-path", self.arguments[0])
            lines = render(path, shown, self.options.get("sections", "all"))
            if not Path(path).is_file():
                logger.info("benchmark-results: %s is absent; writing a note instead", path)
            container = nodes.container()
            nested_parse_with_titles(self.state, StringList(lines, source=str(path)), container)
            return container.children

    app.add_directive("benchmark-results", BenchmarkResults)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    target = (
        sys.argv[1]
        if len(sys.argv) > 1
        else str(Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "reference.json")
    )
    print("\n".join(render(target)))
