"""Tables of ``benchmarks/bench_bytes.py``'s JSON: bytes per frame next to real codecs.

As a Sphinx extension (listed in ``docs/conf.py``) it adds the directive::

    .. bytes-results:: ../benchmarks/results/bytes.json

which reads the file when the page is built (the path is relative to the page) and
inserts one table per data set, the 30 Hz stream table and the quantised record's
accuracy. When the file is absent or unreadable it inserts a note instead, so the
documentation always builds. As a script it prints the same reStructuredText::

    python docs/_ext/bytes_table.py [benchmarks/results/bytes.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from perf_table import _finite, _list_table, add_results_directive

REGENERATE = "python benchmarks/bench_bytes.py"


def _num(value, fmt):
    value = _finite(value)
    return "--" if value is None else format(value, fmt)


def _dataset(data):
    rows = []
    for name, r in (data.get("options") or {}).items():
        rows.append(
            [
                name,
                r.get("group", "--"),
                _num(r.get("bytes_mean"), ",.0f"),
                _num(100 * r["share_of_raw"] if r.get("share_of_raw") is not None else None, ".2f"),
                _num(r.get("mae"), ".4f"),
                _num(r.get("rmse"), ".4f"),
                _num(r.get("median"), ".4f"),
                _num(100 * r["missed"] if r.get("missed") is not None else None, ".1f"),
                _num(100 * r["extra"] if r.get("extra") is not None else None, ".1f"),
                _num(r.get("R"), ".3f"),
            ]
        )
    title = (
        f"{data.get('title', '?')}: {data.get('n_frames', '?')} frames, "
        f"{_num(data.get('components_mean'), '.1f')} components a frame (means)"
    )
    return _list_table(
        title,
        [
            "option",
            "kind",
            "bytes/frame",
            "% of raw",
            "MAE (m)",
            "RMSE (m)",
            "median (m)",
            "missed %",
            "extra %",
            "R",
        ],
        rows,
    )


def _stream(stream):
    if not stream:
        return []
    rows = [[name, _num(v, ",.1f")] for name, v in (stream.get("kbit_s") or {}).items()]
    lines = _list_table(
        f"TUM fr1/xyz, 30 frames as a {stream.get('hz', 30)} Hz stream", ["option", "kbit/s"], rows
    )
    m = stream.get("map")
    if m:
        lines += [
            f"The fused map ends with {m['components_final']} components; a delta is "
            f"{_num(m['delta_bytes_mean'], ',.0f')} bytes a frame on average, the whole "
            f"map {_num(m['whole_float32_bytes_mean'], ',.0f')} bytes in float32 and "
            f"{_num(m['whole_quantized_bytes_mean'], ',.0f')} quantized.",
            "",
        ]
    return lines


def _quantized(datasets):
    rows = []
    for data in datasets.values():
        q = data.get("quantized_vs_float64") or {}
        rows.append(
            [
                data.get("title", "?"),
                _num(q.get("dR_max_abs"), ".4f"),
                _num(q.get("dR_mean"), "+.5f"),
                _num(q.get("dLL_max_abs"), ".4f"),
                _num(q.get("dLL_mean"), "+.5f"),
            ]
        )
    return _list_table(
        "Quantized record against the float64 model, per frame",
        [
            "data",
            "max abs change of R",
            "mean change of R",
            "max abs change of mean log-likelihood (nats/point)",
            "mean change",
        ],
        rows,
    )


def results_to_rst(results):
    if not isinstance(results, dict):
        raise ValueError("the JSON must hold an object at the top level")
    m = results.get("machine") or {}
    s = results.get("settings") or {}
    lines = [
        f"Measured on {m.get('cpu', 'an unknown CPU')} ({m.get('cores', '?')} cores, "
        f"shared with other jobs), {m.get('date', '?')}, with ``{s.get('command', '?')}``"
        f" (voxel {s.get('voxel_size', '?')} m, zstd level {s.get('zstd_level', '?')}, "
        f"Draco compression level {s.get('draco_compression_level', '?')}, "
        f"GMM render {s.get('render', '?')}).",
        "",
    ]
    datasets = results.get("datasets") or {}
    for data in datasets.values():
        lines += _dataset(data)
    lines += _stream(results.get("stream"))
    lines += _quantized(datasets)
    return lines


def missing_note(path, reason):
    reason = str(reason).replace("`", "'")
    return [
        ".. note::",
        "",
        f"   **No byte benchmark results** ({reason}): ``{path}``.",
        f"   Produce them with ``{REGENERATE}`` and build the documentation again.",
        "",
    ]


def render(path, shown_path=None):
    path = Path(path)
    shown = shown_path or str(path)
    if not path.is_file():
        return missing_note(shown, "the file is absent")
    try:
        return results_to_rst(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return missing_note(shown, f"the file could not be read: {exc}")


def setup(app):
    return add_results_directive(app, "bytes-results", render)


if __name__ == "__main__":
    print("\n".join(render(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/bytes.json")))
